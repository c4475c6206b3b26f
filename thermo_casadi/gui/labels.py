"""The window's words for a board's channels: legends, axes, units, the "Now" panel.

The DAQ board's channels give the window's words as they always were
(``heater voltage v``, ``voltage (V)``, ``q (V²)``, ``kc (V²/°C)``); any
other board's come from its :class:`~thermo_casadi.channels.Channels` (a
TCLab: ``heater1``, ``heater1 (%)``, ``T1``). No Tk here: tests read them headless.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..channels import Channels


@dataclass(frozen=True)
class Labels:
    """What the window calls things.

    Attributes
    ----------
    output
        Legend of the measured output (``temperature``, ``T1``).
    input, input_axis
        Legend and axis label of the board's input.
    q_axis
        Axis label of the model input ``q``.
    kc_unit
        Unit of the PI gain ``kc`` (the law's output per °C).
    input_unit
        The input's unit, for the "Now" panel.
    """

    output: str
    input: str
    input_axis: str
    q_axis: str
    kc_unit: str
    input_unit: str


def labels_for(channels: Channels) -> Labels:
    """The window's words for ``channels`` (the DAQ board's: as the window always had them)."""
    if channels.input_column == "voltage_v":
        return Labels("temperature", "heater voltage v", "voltage (V)", "q (V²)", "V²/°C", "V")
    name, unit = channels.input.name, channels.input.unit
    return Labels(
        channels.output.name,
        name,
        f"{name} ({unit})",
        f"q (model input, {unit})",
        f"{unit}/°C",
        unit,
    )


def now_text(latest: Mapping[str, Any], labels: Labels, hold_s: float | None, frozen: bool) -> str:
    """The "Now" panel: temperature, set point, input, q, time, hold left.

    Parameters
    ----------
    latest
        The buffer's latest sample (``t_s``, ``setpoint_c``, ``temperature_c``, ``voltage_v``, ``q``).
    labels
        The board's words (:func:`labels_for`).
    hold_s, frozen
        The hold time left (``None`` outside a hold) and whether the schedule is paused.

    Returns
    -------
    str
    """
    if labels.input_unit == "V":  # the DAQ board's panel, as it was
        u = f"v  {latest['voltage_v']:7.3f} V\nq  {latest['q']:7.3f} V²\n"
    else:
        u = f"u  {latest['voltage_v']:7.2f} {labels.input_unit}\nq  {latest['q']:7.2f} {labels.input_unit}\n"
    return (
        f"T  {latest['temperature_c']:7.2f} °C\nSP {latest['setpoint_c']:7.2f} °C\n{u}"
        f"t  {latest['t_s']:7.1f} s\n"
        f"hold left {'-' if hold_s is None else f'{hold_s:.1f} s'}" + ("\nPAUSED" if frozen else "")
    )

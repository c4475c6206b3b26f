"""What a board's channels are: the input's name, unit and range, the output's, the sample time.

Every board says this once (:attr:`~thermo_casadi.board.driver.Board.channels`,
the TCLab's loop board); the loop, the sequencer, the logs, metrics, reports
and the GUI take names, units and the sample time from it, so no layer
above the board knows which board it drives. The DAQ board's channels give
today's names (``voltage_v``, ``command_v``): its logs are unchanged.

A channel's *column* is its name and its unit's suffix in lower case
(``voltage`` in V -> ``voltage_v``, ``heater1`` in % -> ``heater1_pct``,
``T2`` in C -> ``t2_c``); the command sent to the input is ``command_<suffix>``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from .errors import ConfigError

#: Column suffix of each unit a channel may have.
UNIT_SUFFIXES: Mapping[str, str] = MappingProxyType({"V": "v", "%": "pct", "C": "c", "W": "w", "mW": "mw"})


def unit_suffix(unit: str) -> str:
    """The column suffix of ``unit`` (``V`` -> ``v``, ``%`` -> ``pct``).

    Raises
    ------
    ConfigError
        A unit without a suffix.
    """
    try:
        return UNIT_SUFFIXES[unit]
    except KeyError:
        raise ConfigError(f"channel unit {unit!r}: expected one of {', '.join(UNIT_SUFFIXES)}") from None


def column_unit(column: str, default: str = "") -> str:
    """The unit a column's suffix names (``voltage_v``: ``V``, ``heater1_pct``: ``%``), else ``default``."""
    suffix = column.rpartition("_")[2]
    return next((unit for unit, s in UNIT_SUFFIXES.items() if s == suffix), default)


@dataclass(frozen=True)
class Channel:
    """One named signal with its unit.

    Parameters
    ----------
    name
        Short name (``voltage``, ``heater1``, ``T1``).
    unit
        One of :data:`UNIT_SUFFIXES`.
    """

    name: str
    unit: str

    def __post_init__(self) -> None:
        unit_suffix(self.unit)

    @property
    def column(self) -> str:
        """Its log / dataset column: ``<name>_<suffix>``, lower case."""
        return f"{self.name.lower()}_{unit_suffix(self.unit)}"

    @property
    def label(self) -> str:
        """For axes and messages: ``name (unit)``."""
        return f"{self.name} ({self.unit})"


@dataclass(frozen=True)
class Channels:
    """A board's channels.

    Parameters
    ----------
    input
        What the controller drives (the DAQ's heater voltage, the TCLab's heater 1).
    input_min, input_max
        Its range, in its unit.
    output
        What the controller reads (the chip's temperature, the TCLab's T1); the loop logs it
        as ``temperature_c``.
    dt_s
        The board's sample time, s.
    logged
        Further channels logged every sample (the TCLab's heater 2 and T2), in this order.
    fan
        Whether the board has a fan (without one the loop logs the fan off and never switches it).
    safety
        Host interlock thresholds that fit this board (keys of
        ``runtime.safety.SAFETY_KEYS``), used where a program sets none.
    default_controller
        The board's shipped default controller, a ``gains.json`` relative to the
        configs root (the TCLab's ``tune/tclab_gains.json``), run for
        ``--controller default``; ``None``: the default preset ITSE-tuned on the model.
    board_name
        What messages call the board ("about 3 min on the chip", "on the TCLab").
    rates_c_per_s
        The heating and cooling rates (magnitudes) a program's duration is estimated with.
    error_after_s
        When after a step the metrics take "the error after a step" (3 s on the chip).
    """

    input: Channel
    input_min: float
    input_max: float
    output: Channel
    dt_s: float
    logged: tuple[Channel, ...] = ()
    fan: bool = True
    safety: Mapping[str, float] = field(default_factory=dict)
    default_controller: str | None = None
    board_name: str = "chip"
    rates_c_per_s: tuple[float, float] = (30.0, 20.0)
    error_after_s: float = 3.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.input_min) and math.isfinite(self.input_max)):
            raise ConfigError(
                f"channels: input range {self.input_min!r}..{self.input_max!r}: expected numbers"
            )
        if not self.input_max > self.input_min:
            raise ConfigError(
                f"channels: input range {self.input_min:g}..{self.input_max:g}: expected max > min"
            )
        if not self.dt_s > 0:
            raise ConfigError(f"channels: dt_s = {self.dt_s!r}: expected a time > 0 s")

    @property
    def input_column(self) -> str:
        """The column of the input applied from a sample on (``voltage_v``, ``heater1_pct``)."""
        return self.input.column

    @property
    def command_column(self) -> str:
        """The column of the command sent for the next sample (``command_v``, ``command_pct``)."""
        return f"command_{unit_suffix(self.input.unit)}"

    @property
    def logged_columns(self) -> tuple[str, ...]:
        """The columns of :attr:`logged`."""
        return tuple(c.column for c in self.logged)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``run.yaml`` and dataset sidecars."""
        return {
            "input": {"name": self.input.name, "unit": self.input.unit, "column": self.input_column},
            "input_range": [self.input_min, self.input_max],
            "output": {"name": self.output.name, "unit": self.output.unit},
            "dt_s": self.dt_s,
            "logged": [{"name": c.name, "unit": c.unit, "column": c.column} for c in self.logged],
            "fan": self.fan,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "channels") -> Channels:
        """Read :meth:`to_dict`'s form back (a run folder's ``run.yaml``, a sidecar).

        Raises
        ------
        ConfigError
            A missing or malformed entry, named with ``where``.
        """
        try:
            lo, hi = data["input_range"]
            return cls(
                input=Channel(str(data["input"]["name"]), str(data["input"]["unit"])),
                input_min=float(lo),
                input_max=float(hi),
                output=Channel(str(data["output"]["name"]), str(data["output"]["unit"])),
                dt_s=float(data["dt_s"]),
                logged=tuple(Channel(str(c["name"]), str(c["unit"])) for c in data.get("logged", ())),
                fan=bool(data.get("fan", True)),
            )
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"{where}: {exc!s}: expected input {{name, unit}}, input_range [min, max], "
                "output {name, unit}, dt_s"
            ) from None


def daq_channels(v_max_v: float = 3.5, dt_s: float = 0.055) -> Channels:
    """The DAQ board's channels: heater voltage 0..``v_max_v`` V in, the chip's temperature out.

    Parameters
    ----------
    v_max_v
        The heater limit (the calibration's).
    dt_s
        The sample time.

    Returns
    -------
    Channels
        Column names ``voltage_v`` and ``command_v``, as every DAQ log has them.
    """
    return Channels(Channel("voltage", "V"), 0.0, float(v_max_v), Channel("temperature", "C"), float(dt_s))


def channels_of(board: Any, v_max_v: float = 3.5, dt_s: float = 0.055) -> Channels:
    """``board.channels`` if the board says, else the DAQ board's (a model-backed board, a test double)."""
    found = getattr(board, "channels", None)
    return found if isinstance(found, Channels) else daq_channels(v_max_v, dt_s)

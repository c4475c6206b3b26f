"""``report.png`` of a run, and the side-by-side comparison of several runs.

In the style of the paper's Figs. 10-12: temperature against set point, and
the heater voltage, for the whole run and zoomed on one cycle.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..plotting import new_figure, save_figure
from .metrics import after_text
from .runlog import input_column, input_label


def _input_axis(column: str) -> tuple[str, str]:
    """Legend and axis label of a log's input column (the DAQ board's: heater voltage, voltage (V))."""
    if column == "voltage_v":
        return "heater voltage", "voltage (V)"
    name, unit = input_label(column)
    return name, f"{name} ({unit})"


def zoom_window(log: Mapping[str, np.ndarray], max_span_s: float = 60.0) -> tuple[float, float]:
    """Time span of one cycle to zoom on: cycle 2 of the first cycling stage, else the middle."""
    t = log["t_s"]
    if t.size == 0:
        return 0.0, 1.0
    cycle = log.get("cycle")
    stage = log.get("stage")
    if cycle is not None and stage is not None and np.nanmax(cycle) >= 2:
        cycling_stage = stage[np.flatnonzero(cycle >= 2)[0]]
        pick = (stage == cycling_stage) & (cycle == 2)
        a, b = t[pick][0], t[pick][-1]
        return float(a - 1.0), float(min(b, a + max_span_s) + 1.0)
    span = min(max_span_s, (t[-1] - t[0]) / 2) if t[-1] > t[0] else 1.0
    mid = (t[0] + t[-1]) / 2
    return float(mid - span / 2), float(mid + span / 2)


def plot_run(
    log: Mapping[str, np.ndarray], path: str | Path, title: str, metrics: Mapping[str, Any] | None = None
) -> Path:
    """Write the run report: whole run (left) and one cycle (right).

    Parameters
    ----------
    log
        The run's ``log.csv`` columns (:func:`~thermo_casadi.pcr.runlog.read_run_log`).
    path
        The PNG to write.
    title
        Figure title (program name, and how the run ended).
    metrics
        The run's metrics, for the annotations (optional).

    Returns
    -------
    Path
        ``path``.
    """
    fig, axes = new_figure(2, 2, width=13, height=7.5, sharex=False)
    (ax_t, ax_tz, ax_v, ax_vz) = axes
    col = input_column(log)
    legend, ylabel = _input_axis(col)
    t = log["t_s"]
    a, b = zoom_window(log)
    zoom = (t >= a) & (t <= b)
    for ax, sel, label in ((ax_t, slice(None), "whole run"), (ax_tz, zoom, f"zoom {a:.0f}-{b:.0f} s")):
        ax.plot(t[sel], log["setpoint_c"][sel], color="tab:orange", lw=1.2, label="set point")
        ax.plot(t[sel], log["temperature_c"][sel], color="tab:blue", lw=1.0, label="temperature")
        ax.set_ylabel("temperature (°C)")
        ax.set_title(f"temperature — {label}")
        ax.legend(loc="lower right")
    for ax, sel in ((ax_v, slice(None)), (ax_vz, zoom)):
        ax.plot(
            t[sel],
            log[col][sel],
            color="tab:red",
            lw=0.8,
            drawstyle="steps-post",
            label=legend,
        )
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.set_title("controller output")
        ax.legend(loc="upper right")
    ax_t.sharex(ax_v)
    ax_tz.sharex(ax_vz)
    if metrics:
        run = metrics.get("run", {})
        parts = []
        for key, fmt, unit in (
            ("mean_heating_c_per_s", "{:+.1f}", "C/s heating"),
            ("mean_cooling_c_per_s", "{:+.1f}", "C/s cooling"),
            ("worst_overshoot_c", "{:.2f}", "C max overshoot"),
            ("worst_error_after_s_c", "{:.2f}", f"C max error {after_text(run)} after steps"),
        ):
            if run.get(key) is not None:
                parts.append(f"{fmt.format(run[key])} {unit}")
        if run.get("worst_time_ratio") is not None:
            parts.append(
                f"settling / minimum time {run['mean_time_ratio']:.2f} mean, "
                f"{run['worst_time_ratio']:.2f} worst"
            )
        if parts:
            title = f"{title}\n" + ",  ".join(parts)
    fig.suptitle(title)
    return save_figure(fig, path)


#: The error panel of a comparison spans +-this, in C: a 1 C overshoot must not vanish in a 30-100 C scale.
ERROR_SPAN_C = 1.5
#: The paper's specification, drawn on the error panel: overshoot <= 0.8 C, hold within +-0.1 C.
SPEC_OVERSHOOT_C = 0.8
SPEC_HOLD_C = 0.1


def tracking_error(log: Mapping[str, np.ndarray]) -> np.ndarray:
    """Temperature minus the target it is steered to (``target_c``; ``setpoint_c`` in older logs)."""
    target = log["target_c"] if "target_c" in log else log["setpoint_c"]
    return np.asarray(log["temperature_c"], dtype=float) - np.asarray(target, dtype=float)


def plot_comparison(
    runs: Sequence[tuple[str, Mapping[str, np.ndarray]]],
    path: str | Path,
    title: str = "runs compared",
    *,
    overshoot_c: float = SPEC_OVERSHOOT_C,
    hold_c: float = SPEC_HOLD_C,
) -> Path:
    """Several runs of the same program: one temperature panel per run, their errors to target, voltages.

    The error panel spans +-:data:`ERROR_SPAN_C` with the spec's overshoot and
    hold band drawn: at the scale of a 30-100 C panel a 1 C overshoot is a
    line's width, here it is half the height. Errors beyond the span (the
    transitions themselves) run off the panel, which says so.

    Parameters
    ----------
    runs
        ``(name, log columns)`` per run.
    path
        The PNG to write.
    title
        The figure's title.
    overshoot_c, hold_c
        The overshoot limit and the hold band drawn in the error panel: the
        program's ``spec`` where it states one, else the chip's
        (:data:`SPEC_OVERSHOOT_C`, :data:`SPEC_HOLD_C`).

    Returns
    -------
    Path
        ``path``.
    """
    n = len(runs)
    fig, axes = new_figure(n + 2, 1, width=11, height=2.6 * (n + 2))
    colors = ["tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:cyan", "tab:olive"]
    err_ax = axes[n]
    col = input_column(runs[0][1]) if runs else "voltage_v"
    legend, ylabel = _input_axis(col)
    for level in (overshoot_c, -overshoot_c):
        err_ax.axhline(level, color="tab:red", lw=0.8, ls=":")
    err_ax.axhspan(-hold_c, hold_c, color="tab:green", alpha=0.15, lw=0)
    err_ax.axhline(0.0, color="0.4", lw=0.6)
    for i, (name, log) in enumerate(runs):
        err_ax.plot(log["t_s"], tracking_error(log), color=colors[i % len(colors)], lw=0.9, label=name)
        ax = axes[i]
        ax.plot(log["t_s"], log["setpoint_c"], color="tab:orange", lw=1.2, label="set point")
        ax.plot(log["t_s"], log["temperature_c"], color=colors[i % len(colors)], lw=1.0, label=name)
        ax.set_ylabel("temperature (°C)")
        ax.set_title(name)
        ax.legend(loc="lower right")
        axes[-1].plot(
            log["t_s"],
            log[input_column(log)],
            color=colors[i % len(colors)],
            lw=0.8,
            drawstyle="steps-post",
            label=name,
        )
    err_ax.set_ylim(-ERROR_SPAN_C, ERROR_SPAN_C)
    err_ax.set_ylabel("error (°C)")
    err_ax.set_title(
        f"temperature - target (clipped at ±{ERROR_SPAN_C:g} °C; red: ±{overshoot_c:g} °C overshoot "
        f"spec, green: ±{hold_c:g} °C hold band)"
    )
    err_ax.legend(loc="lower right", ncol=min(n, 6), fontsize=7)  # one row: the errors stay visible
    axes[-1].set_ylabel(ylabel)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_title(legend)
    axes[-1].legend(loc="upper right")
    fig.suptitle(title)
    return save_figure(fig, path)

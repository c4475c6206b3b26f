"""Run metrics computed from a log: transitions, holds and the whole run.

Definitions (also in ``docs/pcr.md``):

* A **transition** starts at the first sample whose target differs from the
  previous target, and lasts until the target changes again (it includes the
  hold that follows). ``delta = to - from``.
* **Ramp rate 10-90 %**: ``0.8 delta / (t90 - t10)``, where ``t10``/``t90`` are
  the first (linearly interpolated) crossings of ``from + 0.1 delta`` and
  ``from + 0.9 delta``. Not reported for steps smaller than 2 C.
* **Settling time** (``settle_s``): from the start of the transition to the
  first sample after which the temperature stays within ``+-band`` (default
  0.5 C) of the target until the segment ends. ``None`` if it never does.
* **Overshoot**: the largest excursion past the target in the direction of
  the step (for cooling: below the target), 0 if none.
* **Hold error**: absolute error from the settling time to the end of the
  segment (mean and max); ``max_error_after_s`` is the max from a fixed delay
  (default 3 s) after the transition started; ``time_within_fine_s`` is the
  time spent within ``+-fine_band`` (default 0.1 C).
* **Energy**: ``sum v^2 / R dt`` when the heater resistance ``R`` is known;
  ``heater_v2_s = sum v^2 dt`` always (named after the input's unit: ``heater_pct2_s``
  in %^2 s on a TCLab).
* The first segment (from the temperature the run started at, usually
  ambient, to the first target) is the **warm-up**: it is listed with
  ``"warmup": true`` and left out of the run's rates and worst cases, which
  describe the program's own transitions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .runlog import input_column

MIN_RAMP_STEP_C = 2.0


def _crossing_time(t: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float | None:
    """First time ``y`` reaches ``level`` (interpolated), or ``None``."""
    hit = y >= level if rising else y <= level
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return None
    k = int(idx[0])
    if k == 0 or y[k] == y[k - 1]:
        return float(t[k])
    frac = (level - y[k - 1]) / (y[k] - y[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def settle_index(error: np.ndarray, band: float) -> int | None:
    """First index after which ``|error| <= band`` holds to the end, or ``None``."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return 0
    k = int(outside[-1]) + 1
    return k if k < error.size else None


def transition_metrics(
    t: np.ndarray,
    temperature: np.ndarray,
    from_c: float,
    to_c: float,
    *,
    band: float = 0.5,
    fine_band: float = 0.1,
    error_after_s: float = 3.0,
) -> dict[str, Any]:
    """Metrics of one segment (transition plus the hold that follows).

    Parameters
    ----------
    t, temperature
        Samples of the segment, starting at the sample where the target changed.
    from_c, to_c
        Previous and new target in C.
    band, fine_band
        Settling band and fine band in C.
    error_after_s
        Delay after the start from which ``max_error_after_s`` is measured.
    """
    delta = to_c - from_c
    rising = delta > 0
    err = temperature - to_c
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    out: dict[str, Any] = {
        "t_start_s": float(t[0]),
        "duration_s": float(t[-1] - t[0] + dt),
        "from_c": float(from_c),
        "to_c": float(to_c),
        "ramp_c_per_s": None,
        "settle_s": None,
        "overshoot_c": float(max(0.0, np.max(err) if rising else np.max(-err))),
    }
    if abs(delta) >= MIN_RAMP_STEP_C:
        t10 = _crossing_time(t, temperature, from_c + 0.1 * delta, rising)
        t90 = _crossing_time(t, temperature, from_c + 0.9 * delta, rising)
        if t10 is not None and t90 is not None and t90 > t10:
            out["ramp_c_per_s"] = 0.8 * delta / (t90 - t10)
    k = settle_index(err, band)
    hold: dict[str, Any] = {"mean_abs_error_c": None, "max_abs_error_c": None}
    if k is not None:
        out["settle_s"] = float(t[k] - t[0])
        settled = np.abs(err[k:])
        hold = {"mean_abs_error_c": float(np.mean(settled)), "max_abs_error_c": float(np.max(settled))}
    late = t >= t[0] + error_after_s - 1e-9
    hold["max_error_after_s_c"] = float(np.max(np.abs(err[late]))) if np.any(late) else None
    hold["error_after_s"] = error_after_s
    hold["time_within_fine_s"] = float(np.count_nonzero(np.abs(err) <= fine_band) * dt)
    out["hold"] = hold
    return out


def segment_starts(target: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Indices where the target changes (the first sample always starts a segment)."""
    change = np.flatnonzero(np.abs(np.diff(target)) > tol) + 1
    return np.concatenate([[0], change]).astype(int)


def _stat(values: list[float | None], fn: Any) -> float | None:
    vals = [v for v in values if v is not None]
    return float(fn(vals)) if vals else None


def after_text(run: Mapping[str, Any]) -> str:
    """When a run's "error after a step" was taken, for messages: ``3 s`` (the chip), ``2 min``."""
    s = float(run.get("error_after_s", 3.0))
    return f"{s / 60:g} min" if s >= 60 and s % 60 == 0 else f"{s:g} s"


def square_key(column: str) -> str:
    """The run key of the input's squared integral: ``heater_v2_s`` (V^2 s), ``heater_pct2_s`` (%^2 s)."""
    return f"heater_{column.rpartition('_')[2]}2_s"


def run_metrics(
    log: Mapping[str, np.ndarray],
    *,
    band: float = 0.5,
    fine_band: float = 0.1,
    error_after_s: float = 3.0,
    heater_resistance_ohm: float | Callable[[np.ndarray], np.ndarray] | None = None,
    loop: Mapping[str, Any] | None = None,
    initial_c: float | None = None,
) -> dict[str, Any]:
    """All metrics of a run from its log columns.

    Parameters
    ----------
    log
        Arrays ``t_s``, ``target_c`` (the step's target; falls back to
        ``setpoint_c``), ``temperature_c`` and the input (``voltage_v``, or the board's
        input column, :func:`~.runlog.input_column`; ``heater_v2_s`` is then in its unit squared).
    band, fine_band, error_after_s
        See :func:`transition_metrics`.
    heater_resistance_ohm
        Heater resistance for the energy in J: ohms, or a function of the
        temperature array (``None``: only ``heater_v2_s``).
    loop
        Loop statistics to copy into the result (jitter, overruns, retries).
    initial_c
        Temperature the first segment starts from (default: the first sample).

    Returns
    -------
    dict
        ``{"transitions": [...], "run": {...}}`` (JSON-ready).
    """
    t = np.asarray(log["t_s"], dtype=float)
    temp = np.asarray(log["temperature_c"], dtype=float)
    target = np.asarray(log["target_c"] if "target_c" in log else log["setpoint_c"], dtype=float)
    volts = np.asarray(log[input_column(log)], dtype=float)  # V on the DAQ board, % on a TCLab
    transitions = []
    if t.size:
        starts = segment_starts(target)
        ends = np.append(starts[1:], t.size)
        prev = float(temp[0]) if initial_c is None else float(initial_c)
        for a, b in zip(starts, ends, strict=True):
            seg = transition_metrics(
                t[a:b],
                temp[a:b],
                prev,
                float(target[a]),
                band=band,
                fine_band=fine_band,
                error_after_s=error_after_s,
            )
            seg["warmup"] = not transitions
            transitions.append(seg)
            prev = float(target[a])
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    v2_s = float(np.sum(volts**2) * dt)
    energy = None
    if callable(heater_resistance_ohm):
        energy = float(np.sum(volts**2 / heater_resistance_ohm(temp)) * dt)
    elif heater_resistance_ohm:
        energy = v2_s / heater_resistance_ohm
    program = [s for s in transitions if not s["warmup"]] or transitions
    heating = [s["ramp_c_per_s"] for s in program if s["to_c"] > s["from_c"]]
    cooling = [s["ramp_c_per_s"] for s in program if s["to_c"] < s["from_c"]]
    run: dict[str, Any] = {
        "total_time_s": float(t[-1] - t[0] + dt) if t.size else 0.0,
        "samples": int(t.size),
        "transitions": len(transitions),
        "mean_heating_c_per_s": _stat(heating, np.mean),
        "mean_cooling_c_per_s": _stat(cooling, np.mean),
        "worst_overshoot_c": _stat([s["overshoot_c"] for s in program], max),
        "worst_hold_error_c": _stat([s["hold"]["max_abs_error_c"] for s in program], max),
        "worst_error_after_s_c": _stat([s["hold"]["max_error_after_s_c"] for s in program], max),
        "error_after_s": error_after_s,
        "unsettled_transitions": sum(1 for s in program if s["settle_s"] is None),
        "warmup_s": transitions[0]["settle_s"] if transitions else None,
        square_key(input_column(log)): v2_s,
        "energy_j": energy,
        "band_c": band,
        "fine_band_c": fine_band,
    }
    if loop:
        run.update({k: v for k, v in loop.items()})
    return {"transitions": transitions, "run": run}

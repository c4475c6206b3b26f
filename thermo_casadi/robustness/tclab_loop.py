"""A program of set points run on a TCLab by a PI-family law, in a plain loop, with its per-step figures.

One sample: the law turns the set point and the last T1 into heater 1 %
(clipped to 0..100), :meth:`~thermo_casadi.board.tclab_board.TCLabBoard.sample`
sends it (heater 2 held) and reads T1 -- "set, then read", so a command
acts from the next sample, the one-sample loop delay the ``default``
preset compensates (``delay_samples: 1``). A step of the program ends
``hold_s`` after T1 first comes inside ``+-hold_band_c`` of its target (the
PCR programs' hold timer), or after ``max_approach_s`` if it never does.

The figures per step are :func:`thermo_casadi.pcr.metrics.transition_metrics`'
(settling into the band for good, overshoot past the target, the error
after settling). ``tests/test_tclab_control.py`` runs the shipped TCLab
controller on ``configs/pcr/tclab_30_50_40.yaml`` with it; the unit-to-unit
spread (:mod:`.tclab_spread`) runs it on each emulated unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..board.tclab_board import TCLabBoard
from ..control.law import ControlLaw
from ..errors import ConfigError
from ..pcr.metrics import transition_metrics
from ..pcr.program import Program

#: The longest a step may take to reach its band before the loop moves on, s.
MAX_APPROACH_S = 1800.0
#: Heater 1's range, %.
HEATER_MAX_PCT = 100.0


@dataclass(frozen=True)
class TCLabRun:
    """A program run on a TCLab.

    Parameters
    ----------
    log
        Columns ``t_s``, ``target_c``, ``temperature_c`` (T1), ``heater_pct`` (heater 1 sent).
    steps
        One :func:`~thermo_casadi.pcr.metrics.transition_metrics` dict per program step
        (``settled``: T1 reached the band and stayed in it to the step's end).
    """

    log: dict[str, np.ndarray]
    steps: tuple[dict[str, Any], ...]

    @property
    def worst_overshoot_c(self) -> float:
        """The largest overshoot past a target over the steps, C."""
        return max(s["overshoot_c"] for s in self.steps)

    @property
    def all_settled(self) -> bool:
        """Every step came into its band and stayed there to its end."""
        return all(s["settle_s"] is not None for s in self.steps)

    def late_error_c(self, after_s: float) -> float:
        """The largest ``|T1 - target|`` from ``after_s`` into each step's hold to its end, C."""
        worst = 0.0
        for s in self.steps:
            t, err = self.log["t_s"], self.log["temperature_c"] - self.log["target_c"]
            start = s["t_start_s"] + s["approach_s"] + after_s
            end = s["t_start_s"] + s["duration_s"]
            late = (t >= start - 1e-9) & (t < end - 1e-9)
            if np.any(late):
                worst = max(worst, float(np.max(np.abs(err[late]))))
        return worst


def run_program(
    lab: TCLabBoard,
    law: ControlLaw,
    program: Program,
    *,
    heater2_pct: float = 0.0,
    max_approach_s: float = MAX_APPROACH_S,
    ambient_from_rest: bool = False,
) -> TCLabRun:
    """Run ``program`` on ``lab`` with ``law`` (its sample time: ``lab.dt_s``).

    Parameters
    ----------
    lab
        An open TCLab board (``open_tclab``); its safety limits apply on every sample.
    law
        The controller law (model input: heater 1 %, output T1 in C).
    program
        The set points and holds (``hold_band_c`` starts each hold).
    heater2_pct
        Heater 2, held.
    max_approach_s
        A step that has not reached its band after this long ends anyway (and counts as not settled).
    ambient_from_rest
        Replace the law's ``ambient_c`` (the model's room) by T1 read at rest before the first
        command, as a TCLab user reads the room before heating (the law needs ``parameters: passed``).

    Returns
    -------
    TCLabRun
    """
    dt = lab.dt_s
    steps = program.flatten()
    t_log: list[float] = []
    target_log: list[float] = []
    y_log: list[float] = []
    u_log: list[float] = []
    y = lab.sample(0.0, heater2_pct).t1_c
    params = law.params
    if ambient_from_rest:
        if not params.size:
            raise ConfigError(
                f"controller {law.name!r}: its numbers are baked in; ambient_from_rest needs passed"
            )
        params = params.copy()
        params[law.param_names.index("ambient_c")] = y
    state = law.initial_state(steps[0].temperature_c, y, params)
    k = 0
    bounds: list[tuple[int, float, float, int]] = []  # first sample, from, to, samples to the band
    prev_target = y
    for step in steps:
        first, inside_at = k, None
        while True:
            elapsed = (k - first) * dt
            if inside_at is None and elapsed >= max_approach_s:
                break
            if inside_at is not None and (k - inside_at) * dt >= step.hold_s:
                break
            u, state, _ = law(step.temperature_c, y, state, params)
            u = min(max(u, 0.0), HEATER_MAX_PCT)
            y = lab.sample(u, heater2_pct).t1_c
            t_log.append(k * dt)
            target_log.append(step.temperature_c)
            y_log.append(y)
            u_log.append(u)
            k += 1
            if inside_at is None and abs(y - step.temperature_c) <= program.hold_band_c:
                inside_at = k
        bounds.append((first, prev_target, step.temperature_c, (inside_at or k) - first))
        prev_target = step.temperature_c
    log = {
        "t_s": np.array(t_log),
        "target_c": np.array(target_log),
        "temperature_c": np.array(y_log),
        "heater_pct": np.array(u_log),
    }
    figures = []
    ends = [b[0] for b in bounds[1:]] + [k]
    for (a, from_c, to_c, approach), b in zip(bounds, ends, strict=True):
        seg = transition_metrics(
            log["t_s"][a:b], log["temperature_c"][a:b], from_c, to_c, band=program.hold_band_c
        )
        seg["approach_s"] = approach * dt
        figures.append(seg)
    return TCLabRun(log, tuple(figures))

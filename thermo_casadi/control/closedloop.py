"""Closed-loop simulation: a controller on a Hammerstein plant, sample by sample.

Sampling convention (the same as :mod:`thermo_casadi.model.simulate`): at
``t_k`` the controller reads ``y_k = C x_k + ambient`` and the set point
``r_k``, computes ``v_k``, and the DAC holds ``v_k`` until ``t_{k+1}``:
``x_{k+1} = Ad x_k + Bd q(u(v_k))`` with the plant's exact zero-order hold.

The plant and the controller are one CasADi step function repeated with
``mapaccum`` over the record, so a 100-s run takes milliseconds and the
controller evaluated is exactly ``controller.function``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..model import HammersteinModel
from ..model.film import MW_PER_W
from .law import DIAGNOSTIC_NAMES, ControlLaw


@dataclass(frozen=True)
class ClosedLoopResult:
    """Samples of a closed-loop run on the grid ``t_k = k * dt``.

    Attributes
    ----------
    t_s, setpoint_c, temperature_c, voltage_v
        Time, set point, plant output (measured at ``t_k``) and the command held
        over ``[t_k, t_{k+1})``, each shape ``(N,)``.
    q
        The plant's ``q(u(v_k))``.
    diagnostics
        The controller's diagnostics by name (see ``ControlLaw.diagnostic_names``).
    controller_state
        States ``s_0 .. s_N`` of the controller, shape ``(N + 1, n_state)``.
    plant_state
        States ``x_0 .. x_N`` of the plant, shape ``(N + 1, n)``.
    """

    t_s: np.ndarray
    setpoint_c: np.ndarray
    temperature_c: np.ndarray
    voltage_v: np.ndarray
    q: np.ndarray
    diagnostics: dict[str, np.ndarray]
    controller_state: np.ndarray
    plant_state: np.ndarray

    @property
    def saturation(self) -> np.ndarray:
        """+1 where the heater was at ``v_max_v``, -1 at zero, 0 otherwise."""
        return self.diagnostics["saturation"]


#: Loop functions kept per controller (one per plant structure and record length).
_MAX_CACHED = 8


def _loop_function(
    controller: ControlLaw, plant: HammersteinModel, n_samples: int, delay_samples: int = 0
) -> ca.Function:
    key = ("loop", plant.structure, n_samples, delay_samples)
    if key in controller._cache:
        return controller._cache[key]
    n = plant.structure.n
    law = controller.function
    xp = ca.SX.sym("x", n)
    s = ca.SX.sym("s", law.size1_in(2))
    r = ca.SX.sym("r")
    P = ca.SX.sym("P", law.size1_in(3))
    theta = ca.SX.sym("theta", plant.structure.n_params)
    Ad = ca.SX.sym("Ad", n, n)
    Bd = ca.SX.sym("Bd", n)
    ambient = ca.SX.sym("ambient")
    y = xp[n - 1] + ambient
    v, s_next, diag = law(r, y, s, P)
    # the loop's delay and the plant's dead time: the linear part gets the voltage of D samples ago
    D = delay_samples + plant.structure.delay
    v_pending = ca.SX.sym("v_pending", max(D, 1))  # oldest first
    v_heater = v_pending[0] if D else v
    pending_next = ca.vertcat(*(v_pending[i] for i in range(1, D)), v) if D else v_pending
    if plant.structure.input == "power":
        # the film heats with 1000 v^2 / R(T) at the temperature of the sample's start
        u = MW_PER_W * v_heater * v_heater / plant.require_film().resistance(y)
    else:
        u = plant.structure.u_of_v(v_heater)
    q = plant.structure.q_of_u(u, theta)
    x_next = ca.mtimes(Ad, xp) + Bd * q
    step = ca.Function(
        "loop_step",
        [xp, s, v_pending, r, P, theta, Ad, Bd, ambient],
        [x_next, s_next, pending_next, y, v_heater, q, diag],
    )
    run = step.mapaccum("loop", n_samples, 3)
    if len(controller._cache) >= _MAX_CACHED:  # PCR programs of many lengths: keep memory bounded
        controller._cache.pop(next(iter(controller._cache)))
    controller._cache[key] = run
    return run


def _voltage_for_q(plant: HammersteinModel, q: float) -> float:
    """The heater voltage whose q is ``q`` (bisection; q(v) increases over the heater's range)."""
    if q <= 0:
        return 0.0
    lo, hi = 0.0, 1.0
    while float(plant.q_of_v(hi)) < q and hi < 1e3:
        hi *= 2
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(plant.q_of_v(mid)) < q else (lo, mid)
    return 0.5 * (lo + hi)


def plant_steady_state(plant: HammersteinModel, temperature_c: float) -> np.ndarray:
    """The plant state that holds ``temperature_c`` with a constant input."""
    A, B, _ = plant.state_space()
    q = (temperature_c - plant.ambient_c) / plant.dc_gain()
    return np.linalg.solve(-A, B.ravel() * q)


def simulate_closed_loop(
    plant: HammersteinModel,
    controller: ControlLaw,
    setpoint_c: Sequence[float] | np.ndarray,
    *,
    initial_temperature_c: float | None = None,
    x0: Sequence[float] | None = None,
    state0: Sequence[float] | None = None,
    params: Any = None,
    delay_samples: int = 0,
) -> ClosedLoopResult:
    """Run ``controller`` on ``plant`` for a set-point sequence (one value per sample).

    Parameters
    ----------
    plant
        The simulated plant (may differ from the controller's model: model error).
    controller
        A :class:`~thermo_casadi.control.law.ControlLaw`; its ``dt_s`` must equal the plant's.
    setpoint_c
        Set point per sample, ``r_0 .. r_{N-1}`` in C.
    initial_temperature_c
        Start in steady state at this temperature (default: the first set point).
    x0
        Explicit initial plant state instead (overrides ``initial_temperature_c``).
    state0
        Initial controller state (default: ``controller.initial_state`` — bumpless).
    params
        ControlLaw parameter vector (default: ``controller.params``).
    delay_samples
        0: the voltage computed at sample ``k`` heats over ``[t_k, t_k+1)``;
        1: over ``[t_k+1, t_k+2)``, as in the board loop (one exchange per
        sample applies the previous sample's voltage). The heater starts with
        the steady-state voltage of the initial temperature. A plant with a
        dead time (``structure.delay``) delays the voltage by that many more samples.

    Returns
    -------
    ClosedLoopResult
    """
    r = np.asarray(setpoint_c, dtype=float).ravel()
    if r.size == 0 or not np.all(np.isfinite(r)):
        raise ValueError("setpoint_c must be a non-empty sequence of finite numbers")
    if abs(plant.dt_s - controller.dt_s) > 1e-12 * plant.dt_s:
        raise ValueError(
            f"inconsistent sample times: plant dt_s = {plant.dt_s!r}, controller dt_s = {controller.dt_s!r}"
        )
    if x0 is None:
        t0 = float(r[0] if initial_temperature_c is None else initial_temperature_c)
        x_init = plant_steady_state(plant, t0)
    else:
        x_init = np.asarray(x0, dtype=float).ravel()
        if x_init.size != plant.structure.n:
            raise ValueError(f"x0: expected {plant.structure.n} values, received {x_init.size}")
    y0 = float(x_init[-1] + plant.ambient_c)
    p = controller.params if params is None else np.asarray(params, dtype=float).ravel()
    s_init = controller.initial_state(r[0], y0, p) if state0 is None else np.asarray(state0, dtype=float)
    Ad, Bd = plant.discretise()
    if delay_samples not in (0, 1):
        raise ValueError(f"delay_samples = {delay_samples!r}: expected 0 or 1")
    q0 = (y0 - plant.ambient_c) / plant.dc_gain()
    v0 = _voltage_for_q(plant, q0)
    if plant.structure.input == "power":  # the bisection found the power; the heater needs volts
        v0 = float(plant.require_film().voltage_for(v0, y0))
    run = _loop_function(controller, plant, r.size, delay_samples)
    pending = np.full(max(delay_samples + plant.structure.delay, 1), v0)
    X, S, _, Y, V, Q, D = run(
        x_init, s_init, pending, r.reshape(1, -1), p, plant.theta, Ad, Bd, plant.ambient_c
    )
    D = np.array(D)
    return ClosedLoopResult(
        t_s=np.arange(r.size) * plant.dt_s,
        setpoint_c=r,
        temperature_c=np.array(Y).ravel(),
        voltage_v=np.array(V).ravel(),
        q=np.array(Q).ravel(),
        diagnostics={name: D[i] for i, name in enumerate(DIAGNOSTIC_NAMES)},
        controller_state=np.vstack([np.reshape(s_init, (1, -1)), np.array(S).T]),
        plant_state=np.vstack([x_init.reshape(1, -1), np.array(X).T]),
    )


def setpoint_steps(levels_c: Sequence[float], hold_s: float | Sequence[float], dt_s: float) -> np.ndarray:
    """A piecewise-constant set point: ``levels_c[i]`` held for ``hold_s`` (each or per level)."""
    holds = np.broadcast_to(np.asarray(hold_s, dtype=float), (len(levels_c),))
    parts = [np.full(max(1, round(h / dt_s)), float(level)) for level, h in zip(levels_c, holds, strict=True)]
    return np.concatenate(parts)


@dataclass(frozen=True)
class StepMetrics:
    """Figures of one set-point step.

    Attributes
    ----------
    overshoot_c
        Largest excursion beyond the new set point in the step direction (>= 0).
    rise_time_s
        10-90 % rise time (``nan`` if never reached).
    settling_time_s
        Time after the step until the output stays within ``band_c`` (``nan`` if never).
    iae_c_s
        Integral of |error| over the window.
    """

    overshoot_c: float
    rise_time_s: float
    settling_time_s: float
    iae_c_s: float


def step_metrics(result: ClosedLoopResult, k_start: int, k_end: int, band_c: float = 0.5) -> StepMetrics:
    """Metrics of the step that starts at sample ``k_start``.

    Parameters
    ----------
    result
        A closed-loop simulation.
    k_start, k_end
        Sample window of the step (the set point changes at ``k_start``).
    band_c
        Settling band in C.

    Returns
    -------
    StepMetrics
        Overshoot, 10-90 % rise time, settling time and IAE.
    """
    t = result.t_s[k_start:k_end] - result.t_s[k_start]
    y = result.temperature_c[k_start:k_end]
    r1 = result.setpoint_c[k_start]
    y0 = result.temperature_c[k_start]
    sign = 1.0 if r1 >= y0 else -1.0
    overshoot = max(0.0, float(np.max(sign * (y - r1))))
    frac = sign * (y - y0) / max(abs(r1 - y0), 1e-12)
    i10, i90 = np.argmax(frac >= 0.1), np.argmax(frac >= 0.9)
    rise = float(t[i90] - t[i10]) if frac.max() >= 0.9 else float("nan")
    outside = np.nonzero(np.abs(y - r1) > band_c)[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == y.size - 1:
        settle = float("nan")
    else:
        settle = float(t[outside[-1] + 1])
    dt = result.t_s[1] - result.t_s[0] if result.t_s.size > 1 else 0.0
    return StepMetrics(overshoot, rise, settle, float(np.sum(np.abs(y - r1)) * dt))

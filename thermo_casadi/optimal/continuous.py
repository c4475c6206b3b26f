"""Minimum-time transitions continuous in time: free final time, multiple shooting, IPOPT.

The heater may switch at any instant. The transition ``[0, T]`` is cut into
``N`` intervals of free length ``h = T / N`` with ``q`` (or ``v``, under a
slew limit) constant on each; the states at the interval ends are decision
variables linked by the exact zero-order hold of ``(A, B)`` over ``h`` --
the Taylor/scaling-and-squaring ZOH of :mod:`thermo_casadi.model.discretize`
is an ordinary CasADi expression, so it is differentiable in ``T``. IPOPT
minimises ``T`` subject to

* **exact**: ``x(T)`` is the steady state of ``T1`` (then ``q_ss`` holds it); or
* **band**: a tail of fixed length on the sample grid follows ``T`` in which
  the temperature stays within ``T1 +- band`` at every sample.

The sample-grid solution (:mod:`.grid`) is the initial guess, so IPOPT
starts from a feasible, nearly optimal point.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..deprecation import renamed_kwargs
from ..errors import ThermoCasadiError
from ..model import HammersteinModel
from ..model.discretize import augmented_norm, squarings_for, zoh
from .grid import GridSolution
from .inverse import q_max, v_of_q_array


@dataclass(frozen=True)
class ContinuousSolution:
    """A free-final-time optimum.

    Attributes
    ----------
    time_s
        Minimum transition time ``T``.
    t_s, q, voltage_v
        Interval start times and the piecewise-constant input, transition and tail.
    node_t_s, temperature_c
        Times and temperatures at the shooting nodes.
    iterations
        IPOPT iterations.
    success
        IPOPT's verdict.
    """

    time_s: float
    t_s: np.ndarray
    q: np.ndarray
    voltage_v: np.ndarray
    node_t_s: np.ndarray
    temperature_c: np.ndarray
    iterations: int
    success: bool


@renamed_kwargs({"v_max": "v_max_v"})
def solve_continuous(
    model: HammersteinModel,
    t0_c: float,
    t1_c: float,
    v_max_v: float,
    guess: GridSolution,
    *,
    band_c: float | None,
    tail_s: float = 16.0,
    intervals: int = 100,
    slew_v_per_s: float | None = None,
) -> ContinuousSolution:
    """Free-final-time minimum-time transition.

    Parameters
    ----------
    model
        Hammerstein model; its ``dt_s`` is the tail's sample time.
    t0_c, t1_c
        From the steady state at ``t0_c`` to ``t1_c``.
    v_max_v
        Heater limit in V.
    guess
        The sample-grid solution of the same problem (initial guess; its time
        bounds ``T`` from above).
    band_c
        ``None``: reach the steady state of ``t1_c`` exactly; else enter
        ``+-band_c`` and stay for ``tail_s``.
    tail_s
        Tail length in s (band problem only).
    intervals
        Shooting intervals of the free-time phase.
    slew_v_per_s
        Optional limit on ``|dv/dt|`` in V/s.
    """
    st = model.structure
    theta = ca.DM(model.theta)
    A_np, B_np, C_np = model.state_space()
    A, B = ca.DM(A_np), ca.DM(B_np)
    C = np.asarray(C_np).ravel()
    dt = float(model.dt_s)
    qmax = q_max(model, v_max_v)
    gain = model.dc_gain()
    x0 = np.linalg.solve(-A_np, B_np.ravel() * (t0_c - model.ambient_c) / gain)
    x1 = np.linalg.solve(-A_np, B_np.ravel() * (t1_c - model.ambient_c) / gain)
    t_upper = max(guess.time_s, dt) * 1.5 + dt
    N = int(intervals)

    opti = ca.Opti()
    T = opti.variable()
    h = T / N
    s_free = squarings_for(augmented_norm(A_np, B_np, t_upper / N))
    Ad_h, Bd_h = zoh(A, B, h, s_free)
    use_v = slew_v_per_s is not None

    def q_of(w):
        return st.q_of_u(st.u_of_v(w), theta) if use_v else w

    W = opti.variable(N)
    X = opti.variable(st.n, N + 1)
    opti.subject_to(X[:, 0] == x0)
    # all N steps as one matrix constraint: the same rows in the same order as one per step
    # (column-major), built in one go instead of N symbolic expressions
    opti.subject_to(X[:, 1:] == ca.mtimes(Ad_h, X[:, :-1]) + ca.mtimes(Bd_h, q_of(W).T))
    upper = v_max_v if use_v else qmax
    opti.subject_to(opti.bounded(0, W, upper))
    opti.subject_to(opti.bounded(0, T, t_upper))
    v_start = float(v_of_q_array(model, np.array([(t0_c - model.ambient_c) / gain]), v_max_v)[0])
    v_end = float(v_of_q_array(model, np.array([(t1_c - model.ambient_c) / gain]), v_max_v)[0])
    if use_v:
        ds = slew_v_per_s * h
        opti.subject_to(opti.bounded(-ds, W[0] - v_start, ds))
        opti.subject_to(opti.bounded(-ds, W[1:] - W[:-1], ds))
    M = 0
    if band_c is None:
        opti.subject_to(X[:, N] == x1)
        if use_v:
            opti.subject_to(opti.bounded(-slew_v_per_s * h, v_end - W[N - 1], slew_v_per_s * h))
    else:
        M = max(1, round(tail_s / dt))
        Ad, Bd = model.discretise()
        Wt = opti.variable(M)
        Xt = opti.variable(st.n, M + 1)
        opti.subject_to(Xt[:, 0] == X[:, N])
        opti.subject_to(Xt[:, 1:] == ca.mtimes(ca.DM(Ad), Xt[:, :-1]) + ca.mtimes(ca.DM(Bd), q_of(Wt).T))
        y_tail = ca.mtimes(ca.DM(C).T, Xt) + model.ambient_c
        opti.subject_to(opti.bounded(t1_c - band_c, y_tail.T, t1_c + band_c))
        opti.subject_to(opti.bounded(0, Wt, upper))
        if use_v:
            opti.subject_to(opti.bounded(-slew_v_per_s * dt, Wt[0] - W[N - 1], slew_v_per_s * dt))
            opti.subject_to(opti.bounded(-slew_v_per_s * dt, Wt[1:] - Wt[:-1], slew_v_per_s * dt))
    opti.minimize(T)

    # initial guess: the grid optimum resampled onto the free-time intervals
    T_guess = max(guess.time_s, dt)
    k_guess = np.minimum((np.arange(N) + 0.5) * T_guess / N / dt, max(guess.samples - 1, 0)).astype(int)
    w_grid = guess.voltage_v if use_v else guess.q
    opti.set_initial(T, T_guess)
    opti.set_initial(W, w_grid[k_guess] if guess.samples > 0 else np.full(N, w_grid[0]))
    opti.set_initial(X, np.linspace(x0, x1, N + 1).T)
    if band_c is not None:
        tail_guess = w_grid[guess.samples : guess.samples + M]
        tail_guess = np.concatenate([tail_guess, np.full(M - tail_guess.size, w_grid[-1])])
        opti.set_initial(Wt, tail_guess)
        opti.set_initial(Xt, np.tile(x1.reshape(-1, 1), (1, M + 1)))
    opti.solver(
        "ipopt",
        {"print_time": False},
        {"print_level": 0, "sb": "yes", "tol": 1e-9, "max_iter": 500},
    )
    try:
        sol = opti.solve()
        success = True
        val = sol.value
    except RuntimeError as exc:
        stats = opti.stats()
        if stats.get("return_status") not in ("Solved_To_Acceptable_Level",):
            raise ThermoCasadiError(
                f"continuous minimum-time problem {t0_c} -> {t1_c} C did not converge "
                f"({stats.get('return_status')}): {exc}"
            ) from exc
        success, val = False, opti.debug.value
    T_opt = float(val(T))
    w = np.atleast_1d(np.array(val(W), dtype=float).ravel())
    x = np.array(val(X), dtype=float).reshape(st.n, N + 1)
    t_int = np.arange(N) * T_opt / N
    node_t = np.arange(N + 1) * T_opt / N
    temps = C @ x + model.ambient_c
    if band_c is not None:
        wt = np.atleast_1d(np.array(val(Wt), dtype=float).ravel())
        xt = np.array(val(Xt), dtype=float).reshape(st.n, M + 1)
        w = np.concatenate([w, wt])
        t_int = np.concatenate([t_int, T_opt + np.arange(M) * dt])
        node_t = np.concatenate([node_t, T_opt + np.arange(1, M + 1) * dt])
        temps = np.concatenate([temps, (C @ xt + model.ambient_c)[1:]])
    if use_v:
        v = np.clip(w, 0.0, v_max_v)
        q = np.asarray(model.q_of_v(v), dtype=float)
    else:
        q = np.clip(w, 0.0, qmax)
        v = v_of_q_array(model, q, v_max_v)
    return ContinuousSolution(
        time_s=T_opt,
        t_s=t_int,
        q=q,
        voltage_v=v,
        node_t_s=node_t,
        temperature_c=temps,
        iterations=int(opti.stats().get("iter_count", 0)),
        success=success,
    )

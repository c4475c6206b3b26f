"""Minimum-time transitions on the sample grid: the heater changes only at samples.

The DAC holds ``q_k`` over sample ``k`` and the linear part is discretised
exactly (zero-order hold), so the temperature samples are affine in the
sequence ``q_0 .. q_{H-1}``::

    y_k = ambient + C Ad^k x0 + sum_{j<k} C Ad^(k-1-j) Bd q_j

With ``0 <= q_k <= q(v_max_v)`` a fixed number of samples ``N`` is feasible
or not by a linear program, and feasibility only grows with ``N``, so the
minimum is found by bisection on ``N``. Two targets:

* **band**: ``|y_k - T1| <= band`` for every ``k = N .. N + M`` (enter the
  band at sample ``N`` and stay in it for a tail of ``M`` samples);
* **exact**: ``x_N`` equals the steady state of ``T1`` (then holding
  ``q_ss`` keeps it there forever).

A slew limit on ``v`` is not linear in ``q``; with one the same problems are
solved as nonlinear programs in ``v`` with IPOPT (minimising the worst band
violation; feasible when it is zero).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..deprecation import renamed_fields
from ..errors import ThermoCasadiError
from ..model import HammersteinModel
from .inverse import q_max, v_of_q_array

#: Feasibility tolerance of the LP/NLP in C (the band is met to this).
FEAS_TOL = 1e-7


@dataclass(frozen=True)
class GridSolution:
    """A minimum-time heater sequence on the sample grid.

    Attributes
    ----------
    samples
        Minimum number of samples ``N`` (the time is ``N dt``).
    time_s
        ``N dt``.
    t_s, q, voltage_v
        The optimal sequence, one value per sample, including the tail.
    temperature_c
        Predicted temperature ``y_0 .. y_H`` (one more sample than inputs).
    lp_solves
        Feasibility problems solved by the bisection.
    """

    samples: int
    time_s: float
    t_s: np.ndarray
    q: np.ndarray
    voltage_v: np.ndarray
    temperature_c: np.ndarray
    lp_solves: int


def prediction_matrices(
    Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(F, G)`` with ``y_k = F[k] @ x0 + G[k] @ q`` for ``k = 0 .. horizon``.

    ``F`` is ``(horizon + 1) x n`` and ``G`` lower-triangular ``(horizon + 1) x horizon``
    (Markov parameters ``C Ad^i Bd``).

    Parameters
    ----------
    Ad, Bd, C
        Discretised linear part.
    horizon
        Number of inputs.

    Returns
    -------
    tuple
        ``(F, G)``.
    """
    n = Ad.shape[0]
    Bd = np.reshape(Bd, (n, 1))
    C = np.reshape(C, (1, n))
    F = np.zeros((horizon + 1, n))
    markov = np.zeros(horizon)
    row = C.copy()
    for k in range(horizon + 1):
        F[k] = row
        if k < horizon:
            markov[k] = (row @ Bd).item()
        row = row @ Ad
    G = np.zeros((horizon + 1, horizon))
    for k in range(1, horizon + 1):
        G[k, :k] = markov[:k][::-1]
    return F, G


def _lp(c: np.ndarray, A: np.ndarray, lba: np.ndarray, uba: np.ndarray, lbx, ubx) -> np.ndarray | None:
    """``min c'x`` s.t. ``lba <= A x <= uba``, ``lbx <= x <= ubx`` with HiGHS; ``None`` if infeasible."""
    nx = c.size
    solver = ca.conic(
        "lp",
        "highs",
        {"a": ca.DM(A).sparsity(), "h": ca.Sparsity(nx, nx)},
        {"error_on_fail": False, "highs": {"output_flag": False}},
    )
    sol = solver(g=c, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
    if not solver.stats()["success"]:
        return None
    return np.array(sol["x"]).ravel()


def _bisect(
    feasible: Callable[[int], np.ndarray | None], n_max: int, what: str
) -> tuple[int, np.ndarray, int]:
    """Smallest ``N`` in ``0 .. n_max`` with a feasible solution (feasibility is monotone in ``N``).

    Gallops up from 0 (0, 1, 2, 4, ...) and then bisects, so the LPs stay
    near the size of the answer: the transitions we meet take a few seconds
    out of the 30 s allowed, and an LP over the whole allowance costs ten
    times one near the answer. Only an unreachable target pays for ``n_max``.
    """
    solves = 0
    lo, n = -1, 0  # lo: the largest N known infeasible
    while True:
        sol = feasible(n)
        solves += 1
        if sol is not None:
            hi, best = n, sol
            break
        if n >= n_max:
            raise ThermoCasadiError(
                f"{what}: not reachable within {n_max} samples; raise --max-time or --v-max"
            )
        lo, n = n, min(n_max, max(1, 2 * n))
    while hi - lo > 1:
        mid = (lo + hi) // 2
        sol = feasible(mid)
        solves += 1
        if sol is None:
            lo = mid
        else:
            hi, best = mid, sol
    return hi, best, solves


@renamed_fields({"v_max": "v_max_v"})
class GridProblem:
    """Minimum-time transitions of one model, heater limit and sample time.

    Parameters
    ----------
    model
        The Hammerstein model (its ``dt_s`` unless ``dt_s`` is given).
    v_max_v
        Heater limit in V (``0 <= v <= v_max_v``).
    dt_s
        Sample time in s.
    slew_v_per_s
        Optional limit on ``|v_k - v_{k-1}| / dt``; ``None``: unlimited.
    """

    def __init__(
        self,
        model: HammersteinModel,
        v_max_v: float,
        dt_s: float | None = None,
        slew_v_per_s: float | None = None,
    ) -> None:
        self.model = model if dt_s is None else model.replace(dt_s=float(dt_s))
        self.v_max_v = float(v_max_v)
        self.dt_s = float(self.model.dt_s)
        self.slew = None if slew_v_per_s is None else float(slew_v_per_s)
        self.q_max = q_max(self.model, self.v_max_v)
        self.Ad, self.Bd = self.model.discretise()
        _, _, C = self.model.state_space()
        self.C = np.asarray(C).ravel()
        self.gain = self.model.dc_gain()

    # -- steady states -----------------------------------------------------------
    def q_steady(self, temperature_c: float) -> float:
        """``q`` that holds ``temperature_c``; raises if outside ``[ambient, T(v_max_v)]``."""
        q = (float(temperature_c) - self.model.ambient_c) / self.gain
        if not 0.0 <= q <= self.q_max:
            t_hi = self.model.ambient_c + self.gain * self.q_max
            raise ThermoCasadiError(
                f"temperature {temperature_c} C cannot be held with 0 <= v <= {self.v_max_v} V: "
                f"the reachable range is {self.model.ambient_c:.2f} .. {t_hi:.2f} C"
            )
        return q

    def x_steady(self, temperature_c: float) -> np.ndarray:
        """Equilibrium state for ``temperature_c``."""
        A, B, _ = self.model.state_space()
        return np.linalg.solve(-A, B.ravel() * self.q_steady(temperature_c))

    # -- the two problems ----------------------------------------------------------
    def band(self, t0_c: float, t1_c: float, band_c: float, tail_s: float, max_s: float) -> GridSolution:
        """Fewest samples to enter ``t1 +- band_c`` and stay there for ``tail_s``."""
        if band_c <= 0:
            raise ThermoCasadiError(f"band = {band_c!r} C: expected a positive number")
        x0 = self.x_steady(t0_c)
        self.q_steady(t1_c)
        tail = max(1, round(tail_s / self.dt_s))
        n_max = max(1, round(max_s / self.dt_s))

        def feasible(n: int) -> np.ndarray | None:
            H = n + tail
            if self.slew is None:
                # secondary objective: least heater energy among the fastest sequences
                return self._band_lp(x0, n, H, t1_c - band_c, t1_c + band_c)
            F, G = prediction_matrices(self.Ad, self.Bd, self.C, H)
            free = F @ x0 + self.model.ambient_c
            rows = slice(n, H + 1)
            lo = t1_c - band_c - free[rows]
            hi = t1_c + band_c - free[rows]
            return self._slew_nlp(G[rows], lo, hi, t0_c, H)

        n, q, solves = _bisect(feasible, n_max, f"{t0_c} -> {t1_c} C within +-{band_c} C")
        return self._solution(n, q, x0, solves)

    def exact(self, t0_c: float, t1_c: float, max_s: float) -> GridSolution:
        """Fewest samples to reach the steady state of ``t1`` exactly (then hold it)."""
        x0 = self.x_steady(t0_c)
        x1 = self.x_steady(t1_c)
        q1 = self.q_steady(t1_c)
        n_state = x0.size
        n_max = max(1, round(max_s / self.dt_s))

        def feasible(n: int) -> np.ndarray | None:
            if n == 0:
                return np.zeros(0) if np.allclose(x0, x1, atol=1e-9) else None
            # x_n = Ad^n x0 + sum_j Ad^(n-1-j) Bd q_j
            cols = np.zeros((n_state, n))
            P = np.eye(n_state)
            for j in range(n - 1, -1, -1):
                cols[:, j] = P @ self.Bd.ravel()
                P = P @ self.Ad
            rhs = x1 - P @ x0
            scale = 1.0 / max(1.0, float(np.abs(rhs).max()))
            if self.slew is None:
                return _lp(
                    np.ones(n),
                    cols * scale,
                    (rhs - 1e-9) * scale,
                    (rhs + 1e-9) * scale,
                    np.zeros(n),
                    np.full(n, self.q_max),
                )
            return self._slew_nlp(cols, rhs - 1e-6, rhs + 1e-6, t0_c, n, t1_c)

        n, q, solves = _bisect(feasible, n_max, f"{t0_c} -> {t1_c} C exactly")
        tail = max(1, round(2.0 / self.dt_s))
        q = np.concatenate([q, np.full(tail, q1)])
        return self._solution(n, q, x0, solves)

    # -- helpers ---------------------------------------------------------------------
    def _slew_nlp(
        self,
        G: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        t0_c: float,
        H: int,
        t_end_c: float | None = None,
    ) -> np.ndarray | None:
        """Feasibility in ``v`` with a slew limit: minimise the worst violation ``s >= 0``."""
        st = self.model.structure
        theta = ca.DM(self.model.theta)
        v = ca.MX.sym("v", H)
        s = ca.MX.sym("s")
        q = st.q_of_u(st.u_of_v(v), theta)
        lin = ca.mtimes(ca.DM(G), q)
        v_prev = ca.vertcat(self._v_steady(t0_c), v[:-1, 0])  # [:-1, 0]: 0x1 when H is 1 ([:-1] gives 1x0)
        dv = v - v_prev
        g = [lin + s, lin - s, dv]
        lbg = [lo, -np.inf * np.ones(lo.size), -self.slew * self.dt_s * np.ones(H)]
        ubg = [np.inf * np.ones(lo.size), hi, self.slew * self.dt_s * np.ones(H)]
        if t_end_c is not None:
            # hold v_ss(T1) afterwards: the last move must respect the slew limit too
            g.append(self._v_steady(t_end_c) - v[-1])
            lbg.append([-self.slew * self.dt_s])
            ubg.append([self.slew * self.dt_s])
        nlp = {"x": ca.vertcat(v, s), "f": s, "g": ca.vertcat(*g)}
        solver = ca.nlpsol(
            "slew",
            "ipopt",
            nlp,
            {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10}},
        )
        x0 = np.concatenate([np.full(H, self._v_steady(t0_c)), [10.0]])
        sol = solver(
            x0=x0,
            lbx=np.concatenate([np.zeros(H), [0.0]]),
            ubx=np.concatenate([np.full(H, self.v_max_v), [np.inf]]),
            lbg=np.concatenate([np.ravel(x) for x in lbg]),
            ubg=np.concatenate([np.ravel(x) for x in ubg]),
        )
        x = np.array(sol["x"]).ravel()
        if x[-1] > 1e-5:
            return None
        return np.asarray(self.model.q_of_v(x[:-1]), dtype=float)

    def _band_lp(self, x0: np.ndarray, n: int, H: int, lo_c: float, hi_c: float) -> np.ndarray | None:
        """Least-energy ``q[0..H-1]`` with ``lo_c <= y_k <= hi_c`` for ``k = n .. H``; ``None`` if none.

        Sparse in state-space form (the states are variables, tied by
        ``x_{k+1} = Ad x_k + Bd q_k``): a few nonzeros per sample instead of
        the dense lower triangle of the Markov-parameter form, which made each
        LP of a 16 s tail cost a tenth of a second.
        """
        ns = self.Ad.shape[0]
        amb = self.model.ambient_c
        if n == 0 and not lo_c <= float(self.C @ x0) + amb <= hi_c:
            return None
        nq = H
        col_x = lambda k: nq + (k - 1) * ns  # noqa: E731  (first column of x_k, k >= 1)
        rows, cols, vals = [], [], []
        Bd = np.ravel(self.Bd)
        for k in range(H):  # x_{k+1} - Ad x_k - Bd q_k = (Ad x0 for k = 0, else 0)
            for i in range(ns):
                r = k * ns + i
                rows += [r, r]
                cols += [col_x(k + 1) + i, k]
                vals += [1.0, -Bd[i]]
                if k >= 1:
                    rows += [r] * ns
                    cols += [col_x(k) + j for j in range(ns)]
                    vals += [-self.Ad[i, j] for j in range(ns)]
        n_dyn = H * ns
        band_rows = range(max(n, 1), H + 1)
        for m, k in enumerate(band_rows):  # lo <= C x_k + ambient <= hi
            rows += [n_dyn + m] * ns
            cols += [col_x(k) + j for j in range(ns)]
            vals += list(self.C)
        n_rows, n_vars = n_dyn + len(band_rows), nq + H * ns
        A = ca.DM.triplet(rows, cols, vals, n_rows, n_vars)
        first = np.zeros(n_dyn)
        first[:ns] = self.Ad @ x0
        lba = np.concatenate([first, np.full(len(band_rows), lo_c - amb)])
        uba = np.concatenate([first, np.full(len(band_rows), hi_c - amb)])
        lbx = np.concatenate([np.zeros(nq), np.full(H * ns, -np.inf)])
        ubx = np.concatenate([np.full(nq, self.q_max), np.full(H * ns, np.inf)])
        c = np.concatenate([np.ones(nq), np.zeros(H * ns)])
        z = _lp(c, A, lba, uba, lbx, ubx)
        return None if z is None else z[:nq]

    def _v_steady(self, temperature_c: float) -> float:
        return float(v_of_q_array(self.model, np.array([self.q_steady(temperature_c)]), self.v_max_v)[0])

    def _solution(self, n: int, q: np.ndarray, x0: np.ndarray, solves: int) -> GridSolution:
        q = np.clip(np.asarray(q, dtype=float), 0.0, self.q_max)
        F, G = prediction_matrices(self.Ad, self.Bd, self.C, q.size)
        y = F @ x0 + G @ q + self.model.ambient_c
        return GridSolution(
            samples=int(n),
            time_s=n * self.dt_s,
            t_s=np.arange(q.size + 1) * self.dt_s,
            q=q,
            voltage_v=v_of_q_array(self.model, q, self.v_max_v),
            temperature_c=y,
            lp_solves=solves,
        )

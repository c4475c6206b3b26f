"""The MPC's quadratic program: prediction linear in q, soft output bands, a CasADi conic solver.

Prediction over ``N`` samples from the estimated state ``x`` and input
disturbance ``d`` (the model is ``x+ = Ad x + Bd (q + d)``, ``y = C x + ambient``)::

    y_{k+j} = ambient + F_j x + G_j (q + d 1),        j = 1 .. N
    x_{k+N} = Ad^N x + Gamma (q + d 1)

Decision ``z = [q_0 .. q_{N-1}, s]``. Cost, for previewed targets ``r_j``,
weights ``w_j`` and the heater applied last ``q_{-1}``::

    sum_j w_j (y_j - r_j)^2 + rho sum_j (q_j - q_{j-1})^2
        + w_N (x_N - x_ss)' P (x_N - x_ss) + mu1 s + mu2 s^2

``rho`` (and the tail's ``rho_t``) are the settings' weights times
``(K / K_4)^2``, ``K`` the model's DC gain and ``K_4`` paper model 4's
(:data:`~thermo_casadi.mpc.settings.WEIGHT_REFERENCE_GAIN`): an input in mW
of heater power moves ~10x fewer degrees per unit than model 4's v^2, and
unscaled weights made such an MPC ~80-130x more reluctant to move the heater
(a 0.2 C error lingering for seconds on the slow 50-ohm chip).

``x_ss`` is the steady state of ``r_N`` and ``P`` the cost-to-go of the best
unconstrained tail (control Riccati equation for ``sum (C e)^2 + rho_t e_q^2``),
so a short horizon still accounts for the slow mode's creep without having
to settle it inside the horizon. Constraints: ``0 <= q_j <= q_hi``
(``q(v_max_v)``, scaled by an estimated gain error), ``s >= 0`` and the soft
output band ``lo_j - s <= y_j <= hi_j + s`` (the controller sets the band:
stay on the current hold until the program moves on, do not overshoot the
target). ``mu1`` is an exact penalty: the band holds whenever it can.

``H``, ``g`` and the constraint bounds are closed-form MX expressions of the
parameters with constant matrices, and one MX function ``(params, warm
start) -> z`` wraps them around the conic solver, so the same function runs
from Python or as generated C.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model import HammersteinModel
from ..optimal.grid import prediction_matrices
from ..optimal.inverse import q_max
from .settings import WEIGHT_REFERENCE_GAIN, MpcSettings

#: A bound this large is no bound (kept finite so every solver and the C code treat it alike).
FREE = 1e6
#: Exact (L1) and quadratic penalty of the band slack, per C.
SLACK_L1 = 1e3
SLACK_L2 = 10.0


def lqr_tail(
    Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, rho: float, iterations: int = 100000
) -> np.ndarray:
    """Stabilising solution of the control Riccati equation for ``sum (C e)^2 + rho e_q^2``.

    The cost-to-go of the best *unconstrained* tail from ``x_N`` to the steady
    state: the output can be held on target while the slow mode settles
    (the zero is minimum phase), so this does not force the horizon to
    settle the slow mode itself. Iterated to a fixed point (numpy only).

    Parameters
    ----------
    Ad, Bd, C
        Discretised linear part.
    rho
        Weight of the input deviation.
    iterations
        Fixed-point iteration limit.

    Returns
    -------
    numpy.ndarray
        The terminal cost matrix.
    """
    n = Ad.shape[0]
    B = np.reshape(Bd, (n, 1))
    Q = np.outer(np.ravel(C), np.ravel(C))
    P = Q.copy()
    for _ in range(iterations):
        K = np.linalg.solve(rho + B.T @ P @ B, B.T @ P @ Ad)
        P_new = Q + Ad.T @ P @ (Ad - B @ K)
        P_new = 0.5 * (P_new + P_new.T)
        if np.max(np.abs(P_new - P)) <= 1e-13 * max(1.0, np.max(np.abs(P))):
            return P_new
        P = P_new
    return P


def solver_options(plugin: str) -> dict:
    """Quiet options for a conic plugin."""
    if plugin == "qrqp":
        return {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}
    if plugin == "osqp":
        return {
            "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polish": True},
            "error_on_fail": False,
        }
    if plugin == "highs":
        return {"highs": {"output_flag": False}, "error_on_fail": False}
    return {"error_on_fail": False}


@dataclass(frozen=True)
class QpLayout:
    """The parameter vector ``[x (n), d, q_prev, q_hi, r (N), w (N), lo (N), hi (N)]``."""

    n: int
    horizon: int

    @property
    def size(self) -> int:
        """Length of the parameter vector."""
        return self.n + 3 + 4 * self.horizon

    def pack(
        self,
        x: np.ndarray,
        d: float,
        q_prev: float,
        q_hi: float,
        r: np.ndarray,
        w: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> np.ndarray:
        """The parameter vector (``lo``/``hi``: use ``-FREE``/``FREE`` where there is no band)."""
        return np.concatenate(
            [np.ravel(x), [d, q_prev, q_hi], np.ravel(r), np.ravel(w), np.ravel(lo), np.ravel(hi)]
        )


class MpcQp:
    """The condensed MPC QP of one model and settings.

    Parameters
    ----------
    model
        The controller's model.
    settings
        Horizon, weights, heater limit and the QP plugin.
    """

    def __init__(self, model: HammersteinModel, settings: MpcSettings) -> None:
        self.model = model
        self.settings = settings
        N = settings.horizon
        Ad, Bd = model.discretise()
        A, B, C = model.state_space()
        C = np.asarray(C).ravel()
        n = Ad.shape[0]
        self.layout = QpLayout(n, N)
        self.q_max = q_max(model, settings.v_max_v)
        self.gain = model.dc_gain()
        F, G = prediction_matrices(Ad, Bd, C, N)
        Gamma = np.zeros((n, N))  # x_N = Ad^N x + Gamma q
        P_pow = np.eye(n)
        for j in range(N - 1, -1, -1):
            Gamma[:, j] = P_pow @ Bd.ravel()
            P_pow = P_pow @ Ad
        Phi = P_pow
        # the weights are per q^2 of a model with model 4's gain: the same per C in any input unit
        self.weight_scale = (self.gain / WEIGHT_REFERENCE_GAIN) ** 2
        P_tail = lqr_tail(Ad, Bd, C, settings.weight_tail_input * self.weight_scale)
        x_per_q = np.linalg.solve(-A, B.ravel())  # steady state per unit q
        self._F, self._G = F, G

        rho = settings.weight_move * self.weight_scale
        G1 = ca.DM(G[1:])
        D = np.eye(N) - np.eye(N, k=-1)
        p = ca.MX.sym("p", self.layout.size)
        x = p[:n]
        d = p[n]
        q_prev = p[n + 1]
        q_hi = p[n + 2]
        o = n + 3
        r = p[o : o + N]
        w = p[o + N : o + 2 * N]
        lo = p[o + 2 * N : o + 3 * N]
        hi = p[o + 3 * N :]
        y_free = ca.mtimes(ca.DM(F[1:]), x) + ca.DM(G[1:].sum(axis=1)) * d + model.ambient_c
        WG = ca.repmat(w, 1, N) * G1
        wN = w[N - 1]
        H_q = (
            2.0 * ca.mtimes(G1.T, WG)
            + ca.DM(2.0 * rho * D.T @ D)
            + 2.0 * wN * ca.DM(Gamma.T @ P_tail @ Gamma)
        )
        x_ss = ca.DM(x_per_q) * (r[N - 1] - model.ambient_c) / self.gain
        s_term = ca.mtimes(ca.DM(Phi), x) + ca.DM(Gamma.sum(axis=1)) * d - x_ss
        e1 = np.zeros(N)
        e1[0] = 1.0
        g_q = (
            2.0 * ca.mtimes(WG.T, y_free - r)
            - 2.0 * rho * q_prev * ca.DM(e1)
            + 2.0 * wN * ca.mtimes(ca.DM(Gamma.T @ P_tail), s_term)
        )
        H = ca.blockcat([[H_q, ca.DM.zeros(N, 1)], [ca.DM.zeros(1, N), ca.DM(2.0 * SLACK_L2)]])
        g = ca.vertcat(g_q, SLACK_L1)
        # rows: G1 q - s <= hi - y_free ;  G1 q + s >= lo - y_free
        A_c = np.block([[G[1:], -np.ones((N, 1))], [G[1:], np.ones((N, 1))]])
        lba = ca.vertcat(-FREE * ca.DM.ones(N), lo - y_free)
        uba = ca.vertcat(hi - y_free, FREE * ca.DM.ones(N))
        self.A = A_c
        #: ``p -> (H, g, lba, uba)``: the QP data, for tests and other solvers.
        self.qp_data = ca.Function("mpc_qp_data", [p], [H, g, lba, uba], ["p"], ["H", "g", "lba", "uba"])
        self.conic = ca.conic(
            "mpc_qp",
            settings.solver,
            {"h": ca.Sparsity.dense(N + 1, N + 1), "a": ca.Sparsity.dense(2 * N, N + 1)},
            solver_options(settings.solver),
        )
        x0 = ca.MX.sym("x0", N + 1)
        lam_x0 = ca.MX.sym("lam_x0", N + 1)
        lam_a0 = ca.MX.sym("lam_a0", 2 * N)
        lbx = ca.vertcat(ca.DM.zeros(N), 0.0)
        ubx = ca.vertcat(ca.DM.ones(N) * q_hi, FREE)
        sol = self.conic(
            h=H, g=g, a=ca.DM(A_c), lba=lba, uba=uba, lbx=lbx, ubx=ubx, x0=x0, lam_x0=lam_x0, lam_a0=lam_a0
        )
        #: ``(p, x0, lam_x0, lam_a0) -> (z, lam_x, lam_a)``: the whole MPC step as one function.
        self.step = ca.Function(
            "mpc_step",
            [p, x0, lam_x0, lam_a0],
            [sol["x"], sol["lam_x"], sol["lam_a"]],
            ["p", "x0", "lam_x0", "lam_a0"],
            ["z", "lam_x", "lam_a"],
        )
        self.n_z = N + 1
        self.n_a = 2 * N

    def predict(self, x: np.ndarray, d: float, q: np.ndarray) -> np.ndarray:
        """Predicted temperatures ``y_1 .. y_N`` for the input sequence ``q``."""
        return self._F[1:] @ np.ravel(x) + self._G[1:] @ (np.ravel(q) + d) + self.model.ambient_c

    def solve(
        self, params: np.ndarray, x0: np.ndarray, lam_x0: np.ndarray, lam_a0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Solve from Python: ``(z, lam_x, lam_a, success)``."""
        z, lx, la = self.step(params, x0, lam_x0, lam_a0)
        ok = bool(self.step.stats().get("success", True))
        return np.array(z).ravel(), np.array(lx).ravel(), np.array(la).ravel(), ok

"""A small Levenberg-Marquardt solver for ``min 0.5 * ||r(x)||^2`` (Nielsen damping).

Generic and self-contained (numpy only): the caller supplies a function that
returns the residual vector and its Jacobian (in this package: a CasADi
function of both). Kept local to control so tuning depends on nothing above
the model layer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LMResult:
    """Outcome of :func:`levenberg_marquardt`.

    Attributes
    ----------
    x
        Solution.
    cost
        ``0.5 * ||r(x)||^2`` at the solution.
    iterations
        Accepted plus rejected steps taken.
    evaluations
        Residual/Jacobian evaluations.
    converged
        Whether a tolerance was met (else the iteration limit was hit).
    message
        Which test stopped it.
    """

    x: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    converged: bool
    message: str


def levenberg_marquardt(
    fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    *,
    max_iterations: int = 100,
    gradient_tol: float = 1e-12,
    step_tol: float = 1e-12,
    cost_tol: float = 1e-15,
) -> LMResult:
    """Minimise ``0.5 ||r(x)||^2`` from ``x0``.

    Parameters
    ----------
    fun
        ``x -> (r, J)`` with ``J = dr/dx`` of shape ``(len(r), len(x))``.
    x0
        Start.
    max_iterations
        Limit on steps (accepted or rejected).
    gradient_tol
        Stop when ``||J^T r||_inf <= gradient_tol * (1 + cost)``.
    step_tol
        Stop when ``||dx|| <= step_tol * (||x|| + step_tol)``.
    cost_tol
        Stop when an accepted step lowers the cost by less than ``cost_tol`` relative.

    Returns
    -------
    LMResult
    """
    x = np.asarray(x0, dtype=float).copy()
    r, J = fun(x)
    evaluations = 1
    cost = 0.5 * float(r @ r)
    A = J.T @ J
    g = J.T @ r
    mu = 1e-3 * float(np.max(np.diag(A))) if A.size else 1.0
    nu = 2.0
    for it in range(1, max_iterations + 1):
        if np.max(np.abs(g)) <= gradient_tol * (1 + cost):
            return LMResult(x, cost, it - 1, evaluations, True, "gradient tolerance")
        try:
            dx = np.linalg.solve(A + mu * np.eye(x.size), -g)
        except np.linalg.LinAlgError:
            mu *= nu
            nu *= 2
            continue
        if np.linalg.norm(dx) <= step_tol * (np.linalg.norm(x) + step_tol):
            return LMResult(x, cost, it, evaluations, True, "step tolerance")
        x_new = x + dx
        r_new, J_new = fun(x_new)
        evaluations += 1
        with np.errstate(over="ignore", invalid="ignore"):  # a wild trial step is just rejected
            cost_new = 0.5 * float(r_new @ r_new) if np.all(np.isfinite(r_new)) else np.inf
        if not np.isfinite(cost_new):
            cost_new = np.inf
        predicted = -float(dx @ g) - 0.5 * float(dx @ A @ dx)
        rho = (cost - cost_new) / predicted if predicted > 0 else -1.0
        if rho > 0:
            improvement = cost - cost_new
            x, r, J, cost = x_new, r_new, J_new, cost_new
            A, g = J.T @ J, J.T @ r
            mu *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
            nu = 2.0
            if improvement <= cost_tol * max(cost, 1e-300):
                return LMResult(x, cost, it, evaluations, True, "cost tolerance")
        else:
            mu *= nu
            nu *= 2
    return LMResult(x, cost, max_iterations, evaluations, False, "iteration limit")

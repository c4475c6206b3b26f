"""The same prediction-error problem solved by IPOPT through ``casadi.nlpsol``.

The Hessian of the Lagrangian is the Gauss-Newton ``J^T J / N`` (upper
triangle, as IPOPT wants: see DESIGN.md), never the exact second derivative
of the simulation, which takes seconds to build and is not needed for a
least-squares problem. The solver is cached per problem shape; data, fixed
values and scaling are NLP parameters, so a second fit of the same structure
re-uses it.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache

import casadi as ca
import numpy as np

from ..lm import SolverReport
from .functions import prediction_function
from .problem import PredictionErrorProblem

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@lru_cache(maxsize=16)
def ipopt_solver(key: tuple, free_idx: tuple[int, ...], n_phi: int, options: tuple) -> ca.Function:
    """Build (once) the IPOPT solver for a problem shape.

    Parameters
    ----------
    key
        ``(structure, dt_s, squarings, lengths, initial_state)`` of the prediction function.
    free_idx
        Indices of the estimated entries of ``phi``.
    n_phi
        Length of ``phi``.
    options
        Sorted ``(name, value)`` pairs of extra IPOPT options (``"ipopt.tol"`` ...).
    """
    lengths = key[3]
    N = sum(lengths)
    n_free = len(free_idx)
    z = ca.MX.sym("z", n_free)
    p = ca.MX.sym("p", 2 * N + n_phi + n_free)
    v = p[:N].T
    y = p[N : 2 * N]
    base = p[2 * N : 2 * N + n_phi]
    scale = p[2 * N + n_phi :]
    select = ca.DM.zeros(n_phi, n_free)
    for j, i in enumerate(free_idx):
        select[i, j] = 1.0
    keep = ca.DM.ones(n_phi)
    for i in free_idx:
        keep[i] = 0.0
    phi = keep * base + ca.mtimes(select, scale * z)
    r = y - prediction_function(*key)(phi, v)
    f = 0.5 * ca.sumsqr(r) / N
    J = ca.jacobian(r, z)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", 0)
    hess = ca.Function("gauss_newton", [z, p, lam_f, lam_g], [ca.triu(lam_f * ca.mtimes(J.T, J) / N)])
    opts = {
        "hess_lag": hess,
        "print_time": False,
        "show_eval_warnings": False,  # IPOPT backs off from trial points that blow up; that is expected
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
    }
    opts.update(dict(options))
    return ca.nlpsol("pem_ipopt", "ipopt", {"x": z, "p": p, "f": f}, opts)


def solve_ipopt(
    problem: PredictionErrorProblem,
    z0: np.ndarray,
    max_iterations: int = 200,
    tol: float = 1e-10,
    verbose: bool = False,
) -> tuple[np.ndarray, SolverReport]:
    """Minimise the problem's ``V`` with IPOPT from ``z0``.

    If the solution needs more ZOH squarings than the solver was built with,
    the problem is rebuilt and IPOPT restarted from there (at most twice).
    The report's log holds IPOPT's per-iteration objective, barrier
    parameter, step and dual infeasibility; ``verbose`` prints IPOPT's own log.

    Returns
    -------
    z, report
        The solution and a :class:`~thermo_casadi.lm.SolverReport`.
    """
    t0 = time.perf_counter()
    build = 0.0
    free_idx = tuple(int(i) for i in np.flatnonzero(problem.free))
    options = (("ipopt.max_iter", int(max_iterations)), ("ipopt.tol", float(tol)))
    if verbose:
        options += (("ipopt.print_level", 5),)
    log: list[dict] = []
    z = np.asarray(z0, dtype=float)
    iterations, evaluations, status = 0, 0, "not_run"
    for _ in range(3):
        key = (problem.structure, problem.dt_s, problem.squarings, problem.lengths, problem.initial_state)
        tb = time.perf_counter()
        solver = ipopt_solver(key, free_idx, len(problem.names), options)
        build += time.perf_counter() - tb
        p = np.concatenate([problem.v.ravel(), problem.y, problem.phi_base, problem.scale])
        lbx = np.where(np.isfinite(problem.lower), problem.lower, -ca.inf)
        ubx = np.where(np.isfinite(problem.upper), problem.upper, ca.inf)
        sol = solver(x0=z, p=p, lbx=lbx, ubx=ubx)
        stats = solver.stats()
        z = np.array(sol["x"]).ravel()
        iterations += int(stats.get("iter_count", 0))
        evaluations += int(stats.get("n_call_nlp_f", 0))
        status = str(stats.get("return_status", "unknown"))
        hist = stats.get("iterations", {})
        for k, obj in enumerate(hist.get("obj", [])):
            log.append(
                {
                    "iteration": len(log),
                    "cost": float(obj),
                    "mu": float(hist["mu"][k]),
                    "step": float(hist["d_norm"][k]),
                    "gradient": float(hist["inf_du"][k]),
                    "accepted": True,
                }
            )
        before = problem.squarings
        problem.residual(z)  # rebuilds the functions if the solution needs more squarings
        if problem.squarings == before:
            break
    wall = time.perf_counter() - t0 - build
    cost = problem.cost(problem.residual(z))
    return z, SolverReport(
        solver="ipopt",
        converged=status in SUCCESS and math.isfinite(cost),
        termination=status,
        iterations=iterations,
        evaluations=evaluations,
        wall_s=wall,
        build_s=build,
        log=tuple(log),
    )

"""Levenberg-Marquardt with Nielsen's damping update; Gauss-Newton as the undamped case.

Minimises ``V(z) = 0.5 / N * ||r(z)||^2`` given ``r`` and its exact Jacobian.
The step solves ``(J^T J + mu I) h = -J^T r`` (the problem's parameters are
column-scaled, so ``mu I`` acts like Marquardt's diagonal scaling). Nielsen's
rule (Madsen, Nielsen & Tingleff, *Methods for non-linear least squares
problems*, 2004) grows ``mu`` by ``nu`` (doubling) after a rejected step and
shrinks it by ``max(min_shrink, 1 - (2 rho - 1)^3)`` after an accepted one,
where ``rho`` is the actual over the predicted decrease (Nielsen's
``min_shrink`` is 1/3; ours is 0.1, so a good model reaches Gauss-Newton steps
in fewer Jacobians). Bounds are kept by projecting each trial point onto the box.

Chord steps: after an accepted step, up to ``chord_steps`` further steps
solve ``(J^T J + mu I) h = -J^T r_new`` with the *old* Jacobian and the new
residual. A residual costs a fraction of a Jacobian (at N = 40,000 about 8 ms
against 0.4 s), so these cheap steps cut the Jacobians per fit (model 4 from
30 % off: 5 instead of 10; MINPACK takes 7-8; ``scripts/bench_identify.py``).
When the ``cost`` rule stops the run, no Jacobian is evaluated at the last point.

Stopping rules (the first that holds ends the run; its name is the
termination reason):

* ``gradient``: ``||J^T r / N||_inf <= gtol``;
* ``step``: ``||h|| <= xtol (||z|| + xtol)``;
* ``cost``: an accepted step lowered ``V`` by less than ``ftol * V``;
* ``zero_residual``: ``V <= 1e-30``;
* ``max_iterations`` / ``no_progress`` (Gauss-Newton: no descent even after halving the step).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .deprecation import renamed_method

ResidualFn = Callable[[np.ndarray], np.ndarray]
ResidualJacFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class LMOptions:
    """Settings of :func:`levenberg_marquardt`.

    Attributes
    ----------
    max_iterations
        Most Jacobian evaluations (outer iterations).
    gtol
        Gradient tolerance on ``||J^T r / N||_inf`` (scaled parameters).
    xtol
        Relative step tolerance.
    ftol
        Relative cost-decrease tolerance of an accepted step.
    tau
        Initial damping ``mu = tau * max(diag(J^T J))``.
    damped
        ``False`` runs Gauss-Newton (``mu = 0``, step halving if the cost rises).
    min_shrink
        Smallest factor ``mu`` is multiplied by after an accepted step
        (Nielsen's rule uses 1/3; 0.1 lets a good model reach Gauss-Newton
        steps in fewer Jacobians).
    chord_steps
        Most extra steps per Jacobian on the cached factorisation (see the module docstring).
    """

    max_iterations: int = 200
    gtol: float = 1e-12
    xtol: float = 1e-10
    ftol: float = 1e-12
    tau: float = 1e-3
    damped: bool = True
    min_shrink: float = 0.1
    chord_steps: int = 4


@dataclass(frozen=True)
class SolverReport:
    """What a solver did.

    Attributes
    ----------
    solver
        ``"lm"``, ``"gn"`` or ``"ipopt"``.
    converged
        Whether a convergence rule (not a limit) ended the run.
    termination
        Name of the rule that ended it.
    iterations
        Outer iterations (Jacobian evaluations for LM/GN; IPOPT's count).
    evaluations
        Residual evaluations.
    wall_s
        Solver time in s (without building functions).
    build_s
        Time spent building CasADi functions for this fit (0 when cached).
    squarings
        ZOH squarings of the functions at the end of the fit.
    rebuilds
        How often the functions were rebuilt with more squarings during the fit.
    jit
        Whether the simulation ran compiled (C) code.
    log
        One entry per iteration: ``{iteration, cost, mu, step, gradient, accepted}``.
    jacobians
        Jacobian evaluations (LM / GN; 0 when the solver does not report them).
    chord_steps
        Accepted steps on a cached factorisation (no Jacobian of their own).
    """

    solver: str
    converged: bool
    termination: str
    iterations: int
    evaluations: int
    wall_s: float
    build_s: float = 0.0
    squarings: int = 0
    rebuilds: int = 0
    jit: bool = False
    log: tuple[dict, ...] = field(default=(), repr=False)
    jacobians: int = 0
    chord_steps: int = 0

    as_dict = renamed_method("as_dict", "to_dict")

    def to_dict(self, with_log: bool = False) -> dict:
        """Plain form for ``result.json``."""
        out = {
            "name": self.solver,
            "converged": self.converged,
            "termination": self.termination,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "build_s": self.build_s,
            "squarings": self.squarings,
            "rebuilds": self.rebuilds,
            "jit": self.jit,
            "jacobians": self.jacobians,
            "chord_steps": self.chord_steps,
        }
        if with_log:
            out["log"] = list(self.log)
        return out


def levenberg_marquardt(
    residual: ResidualFn,
    residual_jacobian: ResidualJacFn,
    z0: np.ndarray,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    options: LMOptions | None = None,
    verbose: bool = False,
) -> tuple[np.ndarray, SolverReport]:
    """Minimise ``0.5 / N ||r(z)||^2`` from ``z0``.

    Parameters
    ----------
    residual
        ``z -> r`` (non-finite entries mark an unusable point).
    residual_jacobian
        ``z -> (r, dr/dz)``.
    z0
        Start.
    lower, upper
        Optional bounds on ``z``.
    options
        :class:`LMOptions` (defaults if ``None``).
    verbose
        Print one line per iteration.

    Returns
    -------
    z, report
        The solution and a :class:`SolverReport`.
    """
    opt = options or LMOptions()
    n = z0.size
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float)
    t0 = time.perf_counter()
    z = np.clip(np.asarray(z0, dtype=float), lo, hi)
    r, J = residual_jacobian(z)
    N = r.size
    cost = 0.5 * float(r @ r) / N
    if not math.isfinite(cost):
        return z, SolverReport(opt_name(opt), False, "start_not_finite", 0, 1, time.perf_counter() - t0)
    A = J.T @ J / N
    g = J.T @ r / N
    mu = opt.tau * float(np.max(np.diag(A))) if opt.damped else 0.0
    nu = 2.0
    evaluations, iteration, accepted_any = 1, 0, True
    jacobians, chords = 1, 0
    log: list[dict] = []
    termination = "max_iterations"
    while iteration < opt.max_iterations:
        gnorm = float(np.max(np.abs(g)))
        if cost <= 1e-30:
            termination = "zero_residual"
            break
        if gnorm <= opt.gtol:
            termination = "gradient"
            break
        h = _solve(A, g, mu)
        step = float(np.linalg.norm(h))
        if step <= opt.xtol * (float(np.linalg.norm(z)) + opt.xtol):
            termination = "step"
            break
        z_new, r_new, cost_new, tries = _trial(residual, z, h, lo, hi, N, opt.damped, cost)
        evaluations += tries
        h = z_new - z
        predicted = 0.5 * float(h @ (mu * h - g)) if opt.damped else -float(g @ h) - 0.5 * float(h @ A @ h)
        accepted = math.isfinite(cost_new) and cost_new < cost
        entry = {"iteration": iteration + 1, "cost": cost, "mu": mu, "step": step, "gradient": gnorm}
        if accepted:
            rho = (cost - cost_new) / predicted if predicted > 0 else 0.0
            small = cost - cost_new <= opt.ftol * cost
            gain = cost - cost_new
            z, r, cost = z_new, r_new, cost_new
            if opt.damped and not small and opt.chord_steps:
                # chord steps: the same damped matrix, the new residual; no new Jacobian
                z, r, cost, tries, small, n_chord = _chord(
                    residual, z, r, cost, gain, J, A, mu, lo, hi, N, opt
                )
                evaluations += tries
                chords += n_chord
                entry["chord_steps"] = n_chord
            if opt.damped:
                mu *= max(opt.min_shrink, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
            entry["accepted"] = True
            entry["cost_after"] = cost
            log.append(entry)
            iteration += 1
            if verbose:
                _print(entry)
            if small:  # converged: the caller evaluates the Jacobian at z if it needs one
                termination = "cost"
                break
            r, J = residual_jacobian(z)
            evaluations += 1
            jacobians += 1
            A = J.T @ J / N
            g = J.T @ r / N
        else:
            entry["accepted"] = False
            log.append(entry)
            if verbose:
                _print(entry)
            if not opt.damped:
                termination = "no_progress"
                accepted_any = False
                break
            mu *= nu
            nu *= 2.0
            if not math.isfinite(mu) or mu > 1e300:
                termination = "no_progress"
                break
            iteration += 1
    converged = termination in ("gradient", "step", "cost", "zero_residual") and accepted_any
    report = SolverReport(
        solver=opt_name(opt),
        converged=converged,
        termination=termination,
        iterations=iteration,
        evaluations=evaluations,
        wall_s=time.perf_counter() - t0,
        log=tuple(log),
        jacobians=jacobians,
        chord_steps=chords,
    )
    return z, report


def opt_name(opt: LMOptions) -> str:
    """``"lm"`` or ``"gn"``."""
    return "lm" if opt.damped else "gn"


def _solve(A: np.ndarray, g: np.ndarray, mu: float) -> np.ndarray:
    M = A + mu * np.eye(A.shape[0])
    try:
        L = np.linalg.cholesky(M)
        return -np.linalg.solve(L.T, np.linalg.solve(L, g))
    except np.linalg.LinAlgError:
        return -np.linalg.lstsq(M, g, rcond=None)[0]


def _chord(residual, z, r, cost, last: float, J, A, mu, lo, hi, N: int, opt: LMOptions):
    """Up to ``opt.chord_steps`` steps ``(A + mu I) h = -J^T r_new / N`` with the old ``J``.

    Each costs one residual (a Jacobian costs about one per parameter more);
    they stop as soon as one does not lower the cost or gains more than half
    of the previous decrease (slow contraction: a fresh Jacobian pays).
    """
    tries, n_chord, small = 0, 0, False
    for _ in range(opt.chord_steps):
        h = _solve(A, J.T @ r / N, mu)
        z_new = np.clip(z + h, lo, hi)
        r_new = residual(z_new)
        tries += 1
        with np.errstate(over="ignore", invalid="ignore"):
            cost_new = 0.5 * float(r_new @ r_new) / N
        if not (math.isfinite(cost_new) and cost_new < cost):
            break
        gain = cost - cost_new
        z, r, cost = z_new, r_new, cost_new
        n_chord += 1
        if gain <= opt.ftol * cost:
            small = True
            break
        if gain > 0.5 * last:
            break
        last = gain
    return z, r, cost, tries, small, n_chord


def _trial(residual: ResidualFn, z, h, lo, hi, N: int, damped: bool, cost0: float):
    """Evaluate the projected trial point; Gauss-Newton halves the step until the cost falls."""
    tries = 0
    for _ in range(1 if damped else 30):
        z_new = np.clip(z + h, lo, hi)
        r_new = residual(z_new)
        tries += 1
        with np.errstate(over="ignore", invalid="ignore"):  # a wild trial point is just rejected
            cost_new = 0.5 * float(r_new @ r_new) / N
        if not math.isfinite(cost_new):
            cost_new = math.inf
        if damped:
            return z_new, r_new, cost_new, tries
        if cost_new < cost0:
            return z_new, r_new, cost_new, tries
        h = h / 2.0
    return z_new, r_new, cost_new, tries


def _print(entry: dict) -> None:
    mark = "+" if entry.get("accepted") else "-"
    print(
        f"  {entry['iteration']:4d} {mark} V={entry['cost']:.6e} mu={entry['mu']:.2e} "
        f"|h|={entry['step']:.2e} |g|={entry['gradient']:.2e}"
    )

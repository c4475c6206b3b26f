"""``fit``: identify one Hammerstein structure from one or more experiments."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..dataset import Dataset
from ..errors import IdentificationError, ThermoCasadiError
from ..lm import LMOptions, levenberg_marquardt
from ..model import HammersteinModel, Structure
from ..model.discretize import squarings_for
from ..model.film import Film, film_from_columns
from .data import Experiment, check_dataset, check_experiments
from .diagnose import (
    bound_hits,
    identifiability_message,
    input_levels,
    model_identifiability,
    pole_problem,
    solver_flags,
    status_of,
)
from .functions import INITIAL_STATES, phi_names, prediction_function
from .ipopt import solve_ipopt
from .problem import SQUARINGS_MARGIN, PredictionErrorProblem, companion_norm
from .records import input_channel_of, units_of
from .result import IdentificationResult, Trace
from .scaling import Scaling
from .start import equation_error_start
from .stats import correlation, fit_metrics, residual_tests, svd_covariance

SOLVERS = ("lm", "gn", "ipopt")


@dataclass(frozen=True)
class FitOptions:
    """How to fit.

    Attributes
    ----------
    initial_state
        ``"steady"``: each experiment starts in the steady state of its first
        voltage; ``"zero"``: at the baseline (state 0); ``"estimate"``: the
        initial state of each experiment is estimated too.
    ambient_c
        ``None`` to estimate the output baseline, or its fixed value in C.
    solver
        ``"lm"`` (Levenberg-Marquardt), ``"gn"`` (Gauss-Newton) or ``"ipopt"``.
    start
        Start values by parameter name (all of them, or none for the automatic
        equation-error start); may include ``ambient_c``.
    fixed
        Parameters held at a value (``a1: 2.6``); they are not estimated.
    bounds
        ``name -> (lower, upper)`` for estimated parameters (and ``ambient_c``).
    max_iterations
        Iteration limit of the solver.
    gtol, xtol, ftol
        Levenberg-Marquardt / Gauss-Newton stopping tolerances (see :mod:`~thermo_casadi.lm`).
    ipopt_tol
        IPOPT's ``tol``.
    jit
        Compile the simulation to C (CasADi ``shell`` compiler): each
        evaluation ~2x faster, ~1.5 s of compilation per structure and
        process; worth it only for many fits of one structure. Falls back
        (with a warning) when no C compiler works.
    verbose
        Print the iteration log.
    """

    initial_state: str = "steady"
    ambient_c: float | None = None
    solver: str = "lm"
    start: Mapping[str, float] = field(default_factory=dict)
    fixed: Mapping[str, float] = field(default_factory=dict)
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    max_iterations: int = 200
    gtol: float = 1e-12
    xtol: float = 1e-10
    ftol: float = 1e-12
    ipopt_tol: float = 1e-10
    jit: bool = False
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.initial_state not in INITIAL_STATES:
            raise IdentificationError(
                f"initial_state = {self.initial_state!r}: expected one of {', '.join(INITIAL_STATES)}"
            )
        if self.solver not in SOLVERS:
            raise IdentificationError(f"solver = {self.solver!r}: expected one of {', '.join(SOLVERS)}")
        if self.ambient_c is not None and not math.isfinite(float(self.ambient_c)):
            raise IdentificationError(f"ambient_c = {self.ambient_c!r}: expected a finite number or None")
        for name, pair in self.bounds.items():
            lo, hi = pair
            if not lo < hi:
                raise IdentificationError(f"bounds.{name} = {pair!r}: expected lower < upper")

    def replace(self, **changes: Any) -> FitOptions:
        """A copy with some fields changed."""
        return FitOptions(**{**asdict(self), **changes})


@dataclass(frozen=True)
class FitSetup:
    """The problem :func:`fit` hands its solver, and what it needs to map the answer back.

    Attributes
    ----------
    experiments
        The checked records (record units).
    core, work
        The linear core structure and the records fed ``u(v_{k-d})`` (record units).
    scaling
        The normalised units (see :mod:`.scaling`).
    names, free
        Entries of ``phi`` and which are estimated.
    offset, factor
        ``phi = offset + factor * phi_n``.
    bounds_n
        The bounds in normalised units (``a_i >= 0`` included).
    phi0_n
        Start of the full normalised vector.
    problem
        The prediction-error problem on the normalised records (bounds included).
    cost0_n
        Its cost at the start.
    start_info, start_s
        How the start was found (values in record units, cost in the record's units) and its time.
    """

    experiments: tuple[Experiment, ...]
    core: Structure
    work: tuple[Experiment, ...]
    scaling: Scaling
    names: tuple[str, ...]
    free: np.ndarray
    offset: np.ndarray
    factor: np.ndarray
    bounds_n: dict[str, tuple[float, float]]
    phi0_n: np.ndarray
    problem: PredictionErrorProblem
    cost0_n: float
    start_info: dict
    start_s: float


def fit_setup(structure: Structure, datasets: Sequence[Dataset] | Dataset, opt: FitOptions) -> FitSetup:
    """Check the data, normalise it, find the start and build the problem :func:`fit` solves.

    Parameters
    ----------
    structure, datasets
        As for :func:`fit`.
    opt
        The fit options.

    Returns
    -------
    FitSetup

    Raises
    ------
    IdentificationError
        As :func:`fit`, for everything before the solver runs.
    """
    _check_names(structure, opt)
    if isinstance(datasets, Dataset):
        datasets = [datasets]
    n_exp = len(datasets)
    names = phi_names(structure, n_exp, opt.initial_state)
    free = np.array([k not in opt.fixed for k in names])
    if opt.ambient_c is not None:
        free[structure.n_params] = False
    experiments = check_experiments(datasets, int(free.sum()), structure.input)
    # the CasADi functions see u(v_{k-d}) as their input: one set serves v / v^2 and every delay
    core, work = structure.linear_core(), linear_inputs(structure, experiments)
    # the solver sees the record in normalised units (see .scaling): the same numbers in any units
    scaling = Scaling.of(work)
    norm = [scaling.experiment(e) for e in work]
    offset, factor = scaling.factors(core, names)
    opt_n = _normalised_options(core, opt, scaling)

    t_start = time.perf_counter()
    theta0, amb0, start_info = _start(core, norm, opt_n)
    phi0_n = np.concatenate([theta0, [amb0], _x0_start(core, norm, theta0, amb0, opt_n)])
    for k, value in opt_n.fixed.items():
        phi0_n[names.index(k)] = float(value)
    if opt_n.ambient_c is not None:
        phi0_n[structure.n_params] = float(opt_n.ambient_c)
    phi0 = offset + factor * phi0_n
    start_info = _start_info_in_record_units(start_info, scaling)
    start_info["values"] = dict(zip(names, phi0.tolist(), strict=True))
    start_s = time.perf_counter() - t_start

    bounds_n = default_bounds(structure, opt_n.bounds)
    problem = PredictionErrorProblem(core, norm, opt.initial_state, phi0_n, free, bounds_n, opt.jit)
    cost0_n = problem.cost(problem.residual(problem.z_start))
    start_info["cost"] = cost0_n * scaling.output**2  # V in the record's units
    return FitSetup(
        experiments=tuple(experiments),
        core=core,
        work=tuple(work),
        scaling=scaling,
        names=names,
        free=free,
        offset=offset,
        factor=factor,
        bounds_n=bounds_n,
        phi0_n=phi0_n,
        problem=problem,
        cost0_n=cost0_n,
        start_info=start_info,
        start_s=start_s,
    )


def fit(
    structure: Structure,
    datasets: Sequence[Dataset] | Dataset,
    options: FitOptions | None = None,
    *,
    validation: Sequence[Dataset] = (),
    name: str = "model",
) -> IdentificationResult:
    """Fit a Hammerstein structure by the (output-error) prediction-error method.

    Minimises ``V = 0.5 / N * sum (y - yhat)^2`` over all estimation
    experiments jointly, ``yhat`` being the simulated model output (paper eqs.
    16-21), with exact CasADi Jacobians.

    Parameters
    ----------
    structure
        The model structure to fit.
    datasets
        One or several estimation experiments (same sample time).
    options
        :class:`FitOptions` (defaults: steady initial state, ambient estimated, LM).
    validation
        Held-out datasets: the fitted model is simulated on them (their initial
        state handled as in ``options``) and scored.
    name
        Name of the model in reports.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    IdentificationError
        If the data cannot identify the structure, the start cannot be
        simulated, or the options do not match the structure.
    """
    t_wall = time.perf_counter()
    opt = options or FitOptions()
    setup = fit_setup(structure, datasets, opt)
    experiments, core, work, scaling = setup.experiments, setup.core, setup.work, setup.scaling
    offset, factor, free, problem = setup.offset, setup.factor, setup.free, setup.problem
    phi0_n, cost0_n, start_info, start_s = setup.phi0_n, setup.cost0_n, setup.start_info, setup.start_s
    datasets = [datasets] if isinstance(datasets, Dataset) else datasets
    z0 = problem.z_start
    if opt.solver == "ipopt":
        z, report = solve_ipopt(problem, z0, opt.max_iterations, opt.ipopt_tol, opt.verbose)
    else:
        lm_opt = LMOptions(
            max_iterations=opt.max_iterations,
            gtol=opt.gtol,
            xtol=opt.xtol,
            ftol=opt.ftol,
            damped=opt.solver == "lm",
        )
        z, report = levenberg_marquardt(
            problem.residual, problem.residual_jacobian, z0, problem.lower, problem.upper, lm_opt, opt.verbose
        )
    report = replace(
        report,
        build_s=report.build_s + problem.build_s,
        squarings=problem.squarings,
        rebuilds=problem.rebuilds,
        jit=problem.jit,
    )

    r_n, Jz = problem.residual_jacobian(z)
    if not np.all(np.isfinite(r_n)):
        raise IdentificationError(
            f"{name} ({structure.label()}): the fit ended at a model that cannot be simulated "
            f"({report.termination}); give start values or bounds"
        )
    phi_n = problem.phi_of(z)
    phi = offset + factor * phi_n
    y = np.concatenate([e.temperature_c for e in work])
    yhat = scaling.output_of(problem.y - r_n)
    r = y - yhat
    n_free = problem.n_free
    metrics = fit_metrics(problem.split(y), problem.split(yhat), experiments[0].dt_s, n_free)
    J_n = -Jz / problem.scale  # d yhat_n / d phi_n: the statistics work in normalised coordinates
    sigma2_n = metrics["sigma2"] / scaling.output**2
    cov_n = svd_covariance(J_n, sigma2_n, problem.free_names)
    f_free = factor[free]
    cov = cov_n.matrix * np.outer(f_free, f_free)  # back to the parameters' own units
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))

    model = HammersteinModel.from_theta(
        structure,
        phi[: structure.n_params],
        ambient_c=float(phi[structure.n_params]),
        dt_s=experiments[0].dt_s,
        name=name,
        source=f"identified by thermo_casadi ({report.solver}, output error) from "
        f"{', '.join(e.name for e in experiments)}",
        film=_film(structure, experiments),
        input_channel=input_channel_of(datasets[0]),
    )
    x0s = _initial_states(core, work, opt.initial_state, phi)
    traces = [
        Trace(e.name, "estimation", e.t_s, e.voltage_v, e.temperature_c, yh)
        for e, yh in zip(experiments, problem.split(yhat), strict=True)
    ]
    tests = residual_tests(problem.split(r), [e.voltage_v for e in work])
    val_metrics, val_traces = _validate(model, validation, opt, n_free)

    corr = correlation(cov)
    warnings = identifiability_warnings(problem.free_names, corr, report)
    flags, ident, more = _diagnose(problem, phi_n, phi0_n, J_n, sigma2_n, model, report, setup.bounds_n)
    ident = {**ident, "covariance_undetermined": list(cov_n.undetermined)}
    warnings += more
    warnings += covariance_warnings(cov_n.undetermined, ident)
    unit = units_of(datasets[0])["output"]
    warnings += initial_state_warnings(traces + val_traces, opt.initial_state, metrics["rmse_c"], unit)
    grown = [  # in normalised units: a 10^4-fold growth means the same in any units
        k
        for k, v0, v in zip(structure.param_names, phi0_n, phi_n, strict=False)
        if abs(v) > 1e4 * max(abs(v0), 1e-3)
    ]
    if grown:
        warnings.append(
            f"{', '.join(grown)} grew more than 10^4-fold from the start: this structure seems to have no "
            f"finite optimum on these data (e.g. a pole running off to infinity); bound them or drop it"
        )
    if problem.jit_error:
        warnings.append(f"jit requested but unavailable, ran uncompiled: {problem.jit_error}")
    if problem.cost(r_n) > cost0_n * (1 + 1e-9):
        warnings.insert(
            0, f"the fit ended worse than it started (V {metrics['v']:.4g} > {start_info['cost']:.4g})"
        )
        report = replace(report, converged=False)
    return IdentificationResult(
        name=name,
        model=model,
        estimated=dict(zip(problem.free_names, phi[problem.free].tolist(), strict=True)),
        std=dict(zip(problem.free_names, std.tolist(), strict=True)),
        correlation=corr,
        condition=cov_n.condition,
        initial_states=tuple(tuple(x) for x in x0s),
        metrics=metrics,
        validation=tuple(val_metrics),
        residual_tests=tests,
        solver=report,
        start={**start_info, "wall_s": start_s},
        options=_plain_options(opt),
        wall_s=time.perf_counter() - t_wall,
        warnings=tuple(warnings),
        traces=tuple(traces + val_traces),
        status=status_of(flags),
        flags=tuple(flags),
        identifiability=ident,
        units=units_of(datasets[0]),
    )


def _film(structure: Structure, experiments: Sequence[Experiment]) -> Film | None:
    """The film law of a power model, from the records' ``film_ohm`` and temperature columns."""
    if structure.input != "power":
        return None
    have = [e for e in experiments if e.film_ohm is not None]
    if not have:
        raise IdentificationError(
            f"{experiments[0].name}: input: power needs a film_ohm column (the film resistance per "
            "sample) to learn the film's R(T); record the dataset with this version of thermo-casadi"
        )
    t = np.concatenate([e.temperature_c for e in have])
    r = np.concatenate([e.film_ohm for e in have])
    return film_from_columns(t, r)


def simulate_experiment(
    model: HammersteinModel, experiment: Experiment, initial_state: str
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate ``model`` on one experiment's voltages: ``(predicted_c, x0)``.

    ``initial_state="estimate"`` fits only the initial state (parameters
    held), which is how a model with estimated initial states is validated.
    """
    if initial_state == "estimate":
        n = model.structure.n
        core, (work,) = model.structure.linear_core(), linear_inputs(model.structure, [experiment])
        names = phi_names(core, 1, "estimate")
        theta = np.asarray(model.theta)
        x0_guess = _x0_start(core, [work], theta, model.ambient_c, FitOptions("estimate"))
        phi0 = np.concatenate([theta, [model.ambient_c], x0_guess])
        free = np.array([k.startswith("x0_") for k in names])
        scaling = Scaling.of([work])  # as in fit: the same answer in any units
        offset, factor = scaling.factors(core, names)
        phi0_n = (phi0 - offset) / factor
        problem = PredictionErrorProblem(core, [scaling.experiment(work)], "estimate", phi0_n, free)
        z, _ = levenberg_marquardt(problem.residual, problem.residual_jacobian, problem.z_start)
        x0 = (offset + factor * problem.phi_of(z))[-n:]
    else:
        x0 = (
            model.steady_state(experiment.drive(model.structure.input)[0])
            if initial_state == "steady"
            else np.zeros(model.structure.n)
        )
    sim = model.replace(dt_s=experiment.dt_s).simulate(experiment.drive(model.structure.input), x0=x0)
    return sim.temperature_c, np.asarray(x0)


def _diagnose(
    problem, phi_n, phi0_n, J_n, sigma2_n, model, report, bounds_n
) -> tuple[list[str], dict, list[str]]:
    """Flags (see :mod:`.diagnose`), the identifiability analysis and the warnings they raise.

    Everything is judged in the normalised coordinates the problem is built in
    (``phi_n``, ``J_n = d yhat_n / d phi_n``, ``sigma2_n``, the bounds
    ``bounds_n``), so no verdict depends on the record's units; the baseline's
    standard error is measured against the output's spread (1 there), not
    against its value.
    """
    flags: list[str] = []
    warnings: list[str] = []
    free = problem.free
    names = problem.free_names
    sizes = np.abs(phi_n[free])
    if "ambient_c" in names:
        sizes[names.index("ambient_c")] = 1.0
    ident = model_identifiability(J_n, phi_n[free], names, sigma2_n, sizes)
    record_s = sum(problem.lengths) * model.dt_s
    pole = pole_problem(model.poles(), record_s)
    if pole:
        flags.append("unstable")
        warnings.append(f"unstable: {pole}; this is not a model of a stable thermal system")
    hits = bound_hits(names, phi_n[free], phi0_n[free], bounds_n)
    if hits:
        flags.append("at_bound")
        warnings.append(
            f"at_bound: {', '.join(hits)} ended on a bound: the optimum lies outside the allowed region "
            f"(for a_i >= 0: the data want an unstable or integrating model; try another structure)"
        )
    message = identifiability_message(ident, input_levels(problem.v), problem.structure.m)
    if message:
        flags.append("unidentifiable")
        warnings.append(message)
    flags += solver_flags(report.termination, report.converged)
    return flags, ident, warnings


def linear_inputs(structure: Structure, experiments: Sequence[Experiment]) -> list[Experiment]:
    """The experiments with ``voltage_v`` replaced by what the linear core is fed: ``u(v_{k-d})``.

    Used with :meth:`~thermo_casadi.model.Structure.linear_core` (input ``v``,
    no delay), so that the built functions do not depend on ``input`` or ``delay``.
    """
    return [
        Experiment(
            e.name,
            e.t_s,
            structure.delayed(structure.u_of_v(e.drive(structure.input))),
            e.temperature_c,
            e.dt_s,
        )
        for e in experiments
    ]


def identifiability_warnings(names: Sequence[str], corr: np.ndarray, report) -> list[str]:
    """Plain-language warnings: no convergence, nearly collinear pairs of estimates."""
    out = []
    if not report.converged:
        out.append(f"the solver did not converge ({report.termination}); the estimate may not be the optimum")
    limit = 0.9999
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(corr[i, j]) > limit:
                out.append(
                    f"{names[i]} and {names[j]} are correlated by {corr[i, j]:+.6f}: the data hardly tell "
                    f"them apart (fix one, or use a richer input)"
                )
    return out


def initial_state_warnings(
    traces: Sequence[Trace], initial_state: str, rmse_c: float, unit: str = "C"
) -> list[str]:
    """Warn when the first sample does not fit the assumed initial state.

    A record that starts at ambient with the heater already on at ``t_0`` is
    *not* in the steady state of its first voltage; ``steady`` then makes the
    first seconds wrong and inflates the ISE of every model alike.

    Parameters
    ----------
    traces
        Measured and predicted output per experiment.
    initial_state
        The mode the fit used (named in the message).
    rmse_c
        The fit's RMSE (the first sample must miss by clearly more).
    unit
        Output unit for the message (the record's ``output_unit``).
    """
    # y_0 = C x_0 + ambient depends on the initial state alone, not on any input
    misses = [(tr, abs(float(tr.residual_c[0]))) for tr in traces]
    misses = [(tr, first) for tr, first in misses if first > max(2.0, 10.0 * rmse_c)]
    if not misses:
        return []
    # one warning for all the records it concerns (five records: once, not five times)
    where = ", ".join(f"{tr.role} {tr.name}" for tr, _ in misses)
    worst = max(first for _, first in misses)
    by = f"{worst:.2f}" if len(misses) == 1 else f"up to {worst:.2f}"
    this = "this record" if len(misses) == 1 else "these records"
    return [
        f"{where}: the first sample misses by {by} {unit} (RMSE {rmse_c:.3g} "
        f"{unit}): the initial state '{initial_state}' may not fit {this} ('zero' if it starts "
        f"at ambient with the heater off before t_0, else 'estimate' -- or '--initial-state auto', "
        f"which picks it), or the baseline is off"
    ]


def default_bounds(
    structure: Structure, bounds: Mapping[str, tuple[float, float]]
) -> dict[str, tuple[float, float]]:
    """The user's bounds, plus ``a_i >= 0`` for every denominator coefficient not bounded by the user.

    All ``a_i > 0`` is necessary for a stable linear part (Hurwitz); a thermal
    system is stable, and keeping the solver out of unstable models keeps the
    simulated output finite.
    """
    out = {k: (0.0, math.inf) for k in structure.a_names}
    out.update(bounds)
    return out


# -- helpers -------------------------------------------------------------------
#: Statuses after which :func:`fit_retrying` fits once more.
RETRY_STATUSES = ("max_iterations", "not_converged")


def fit_retrying(
    structure: Structure,
    datasets: Sequence[Dataset] | Dataset,
    options: FitOptions | None = None,
    *,
    validation: Sequence[Dataset] = (),
    name: str = "model",
) -> tuple[IdentificationResult, bool]:
    """:func:`fit`, and once more from where it stopped if it hit a limit.

    A fit whose status is in :data:`RETRY_STATUSES` is refitted from its end
    point (parameters and ambient) with twice the iteration limit; the retry
    replaces it when it reaches a cost no higher. A retry that stops again
    keeps its ``max_iterations`` / ``not_converged`` flag, so the caller
    still sees that the result is not a converged optimum.

    Parameters
    ----------
    structure, datasets, options, validation, name
        As for :func:`fit`.

    Returns
    -------
    result, retried
        The result to use and whether it is the retry's.

    Raises
    ------
    IdentificationError
        As :func:`fit` (for the first fit; a retry that fails keeps the first result).
    """
    opt = options or FitOptions()
    first = fit(structure, datasets, opt, validation=validation, name=name)
    if first.status not in RETRY_STATUSES:
        return first, False
    again_opt = opt.replace(
        start={**first.params, "ambient_c": first.model.ambient_c}, max_iterations=2 * opt.max_iterations
    )
    try:
        again = fit(structure, datasets, again_opt, validation=validation, name=name)
    except ThermoCasadiError:  # e.g. the end point cannot be simulated: keep the first result
        return first, False
    if again.metrics["v"] <= first.metrics["v"]:
        limit = opt.max_iterations
        note = f"stopped at {limit} iterations; refitted from there with {2 * limit}"
        return replace(again, warnings=(note, *again.warnings)), True
    return first, False


def _check_names(structure: Structure, opt: FitOptions) -> None:
    allowed = (*structure.param_names, "ambient_c")
    for what, mapping in (("fixed", opt.fixed), ("bounds", opt.bounds), ("start", opt.start)):
        for key in mapping:
            if key not in allowed:
                raise IdentificationError(
                    f"{what}.{key}: not a parameter of ({structure.label()}); its parameters are "
                    f"{', '.join(allowed)}"
                )
    if opt.start and not all(k in opt.start for k in structure.param_names):
        missing = [k for k in structure.param_names if k not in opt.start]
        raise IdentificationError(
            f"start: give all parameters or none (automatic start); missing {', '.join(missing)}"
        )


def _start_info_in_record_units(info: dict, scaling: Scaling) -> dict:
    """How the start was found on the normalised record: bandwidths in 1/s, costs in output units."""
    out = dict(info)
    if "lambda_per_s" in out:
        out["lambda_per_s"] = out["lambda_per_s"] / scaling.time_s
        out["candidates"] = [
            {**c, "lambda_per_s": c["lambda_per_s"] / scaling.time_s, "cost": c["cost"] * scaling.output**2}
            for c in out["candidates"]
        ]
    return out


def _start(structure: Structure, experiments: Sequence[Experiment], opt: FitOptions):
    known_amb = opt.ambient_c if opt.ambient_c is not None else opt.fixed.get("ambient_c")
    if opt.start:
        theta = np.array([float(opt.start[k]) for k in structure.param_names])
        for k, value in opt.fixed.items():
            if k in structure.param_names:
                theta[structure.param_names.index(k)] = float(value)
        amb = known_amb if known_amb is not None else opt.start.get("ambient_c")
        if amb is None:
            amb = float(min(e.temperature_c[0] for e in experiments))
        return theta, float(amb), {"method": "given"}
    if structure.poles != "free":
        # real poles: the companion structure's start, its roots turned into rates
        shared = {k: v for k, v in opt.fixed.items() if k not in structure.a_names}
        theta, amb, info = _start(structure.companion(), experiments, opt.replace(fixed=shared))
        theta = structure.theta_from_companion(theta)
        for k, value in opt.fixed.items():
            if k in structure.param_names:
                theta[structure.param_names.index(k)] = float(value)
        return theta, amb, {**info, "from": "companion roots"}
    mode = "steady" if opt.initial_state == "estimate" else opt.initial_state
    lengths = tuple(len(e) for e in experiments)
    v = np.concatenate([e.drive(structure.input) for e in experiments]).reshape(1, -1)
    y = np.concatenate([e.temperature_c for e in experiments])
    dt = experiments[0].dt_s

    def simulated_cost(theta: np.ndarray, amb: float) -> float:
        for k, value in opt.fixed.items():
            if k in structure.param_names:
                theta = theta.copy()
                theta[structure.param_names.index(k)] = float(value)
        s = squarings_for(companion_norm(structure, theta, dt)) + SQUARINGS_MARGIN
        f = prediction_function(structure, dt, s, lengths, mode)
        r = y - np.asarray(f(np.concatenate([theta, [amb]]), v)).ravel()
        value = 0.5 * float(r @ r) / r.size
        return value if math.isfinite(value) else math.inf

    theta, amb, info = equation_error_start(structure, experiments, known_amb, simulated_cost)
    for k, value in opt.fixed.items():
        if k in structure.param_names:
            theta[structure.param_names.index(k)] = float(value)
    return theta, amb, {"method": "equation_error", **info}


def _x0_start(structure, experiments, theta, amb, opt: FitOptions) -> np.ndarray:
    """Initial-state guesses for ``initial_state: estimate``: the steady state, scaled to ``y_0``."""
    if opt.initial_state != "estimate":
        return np.zeros(0)
    model = HammersteinModel.from_theta(structure, theta, ambient_c=amb)
    out = []
    for e in experiments:
        dev = float(e.temperature_c[0]) - amb
        x = model.steady_state(float(e.drive(structure.input)[0]))
        if not np.all(np.isfinite(x)):  # a_n = 0 (an integrator) has no steady state: at rest at y_0
            x = np.r_[np.zeros(structure.n - 1), dev]
        elif abs(x[-1]) > 1e-9:
            x = x * (dev / x[-1])
        else:
            x = np.r_[x[:-1], dev]
        out.append(x)
    return np.concatenate(out)


def _initial_states(
    structure: Structure, experiments: Sequence[Experiment], initial_state: str, phi: np.ndarray
) -> list[np.ndarray]:
    """The state at ``t_0`` of each experiment (fed ``u``, record units) for the full vector ``phi``."""
    n = structure.n
    theta = phi[: structure.n_params]
    model = HammersteinModel.from_theta(structure, theta)
    out = []
    for i, e in enumerate(experiments):
        if initial_state == "estimate":
            start = structure.n_params + 1 + i * n
            out.append(phi[start : start + n])
        elif initial_state == "steady":
            out.append(model.steady_state(float(e.drive(structure.input)[0])))
        else:
            out.append(np.zeros(n))
    return out


def _normalised_options(structure: Structure, opt: FitOptions, scaling: Scaling) -> FitOptions:
    """``opt`` with its values (start, fixed, bounds, ambient) in :mod:`.scaling`'s normalised units."""
    amb = None if opt.ambient_c is None else scaling.value_of(structure, "ambient_c", opt.ambient_c)
    return opt.replace(
        start=scaling.mapping(structure, opt.start),
        fixed=scaling.mapping(structure, opt.fixed),
        bounds=scaling.bounds(structure, opt.bounds),
        ambient_c=amb,
    )


def covariance_warnings(undetermined: Sequence[Mapping], ident: Mapping) -> list[str]:
    """Name the directions the covariance leaves out, unless the identifiability message names them.

    Parameters
    ----------
    undetermined
        :attr:`~thermo_casadi.identify.stats.Covariance.undetermined`.
    ident
        The identifiability analysis (its ``not_meaningful`` names are reported already).
    """
    told = set(ident.get("not_meaningful", ()))
    out = []
    for d in undetermined:
        if set(d["terms"]) <= told:
            continue
        text = " ".join(f"{w:+.2f} {k}" for k, w in d["terms"].items())
        out.append(
            f"undetermined direction ({text}) [column-scaled; singular value {d['singular_value']:.1e}]: "
            f"the output does not change along it, so the standard errors of {', '.join(d['terms'])} "
            f"leave it out"
        )
    return out


def _validate(model, validation: Sequence[Dataset], opt: FitOptions, n_free: int):
    metrics, traces = [], []
    for i, d in enumerate(validation):
        e = check_dataset(d, d.path.name if d.path else str(d.meta.get("name", f"<validation {i + 1}>")))
        if abs(e.dt_s - model.dt_s) > 0.01 * model.dt_s:
            raise IdentificationError(
                f"{e.name}: validation sample time {e.dt_s:.6g} s differs from the estimation data's "
                f"{model.dt_s:.6g} s"
            )
        yhat, _ = simulate_experiment(model, e, opt.initial_state)
        m = fit_metrics([e.temperature_c], [yhat], e.dt_s, n_free)
        metrics.append({"name": e.name, **m})
        traces.append(Trace(e.name, "validation", e.t_s, e.voltage_v, e.temperature_c, yhat))
    return metrics, traces


def _plain_options(opt: FitOptions) -> dict:
    out = asdict(opt)
    out["start"] = dict(opt.start)
    out["fixed"] = dict(opt.fixed)
    out["bounds"] = {k: list(v) for k, v in opt.bounds.items()}
    return out

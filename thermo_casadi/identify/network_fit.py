"""Prediction-error identification of the gray-box thermal network (``structure: network``).

The anchor is MATLAB's ``nlgreyest``: named physical parameters, each free or
fixed, with bounds; several experiments fitted jointly; initial states at
ambient or estimated per experiment; standard errors from the Gauss-Newton
Hessian. The prediction is the CasADi integrator of
:mod:`thermo_casadi.model.network` repeated with ``mapaccum`` over each record
(output error: the model is simulated from the input alone), and the exact
Jacobian of all residuals comes from CasADi's AD; Levenberg-Marquardt
(:mod:`thermo_casadi.lm`) runs on scaled parameters.

Which parameters the data determine is physics, not software: with the fan
in one state only, a single output ``T1`` fixes four transfer-function
coefficients, one fewer than ``C1, C2, G12, G1a, G2a``; records with the fan
on *and* off fix all of them and the fan factor. The film's ``R0, A, B`` only
scale the power and are fixed by default from the record's own ``film_ohm``
column (the board's calibration).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..dataset import Dataset
from ..errors import IdentificationError
from ..lm import LMOptions, SolverReport, levenberg_marquardt
from ..model import HammersteinModel
from ..model.film import MW_PER_W, Film, film_from_columns
from ..model.network import DEFAULT_SUBSTEPS, NETWORK_PARAM_NAMES, POSITIVE, NetworkModel, network_simulation
from .data import check_dataset
from .diagnose import (
    bound_hits,
    identifiability_message,
    input_levels,
    model_identifiability,
    solver_flags,
    status_of,
)
from .result import ScoredFit, Trace
from .stats import correlation, covariance, fit_metrics, residual_tests

#: The film's law R(T) = R0 (1 + A T + B T^2): measured by calibration, not estimated by default.
FILM_LAW: tuple[str, ...] = ("R0_ohm", "A", "B")
#: What a network job estimates by default: everything but the film's law.
DEFAULT_FREE: tuple[str, ...] = tuple(k for k in NETWORK_PARAM_NAMES if k not in FILM_LAW)
NETWORK_INITIAL_STATES: tuple[str, ...] = ("zero", "estimate")


@dataclass(frozen=True)
class NetworkSpec:
    """What to estimate and from where (the job's choice).

    Attributes
    ----------
    free
        Names from :data:`~thermo_casadi.model.network.NETWORK_PARAM_NAMES` to estimate.
    fixed
        Values of parameters held (default for ``R0_ohm, A, B``: the film law
        learned from the records' ``film_ohm`` column).
    start
        Start values of free parameters (default: from ``start_model``, else a generic chip).
    bounds
        ``name -> (lower, upper)``; positive parameters are kept above 1e-6 of their start.
    initial_state
        ``"zero"`` (records start at ambient, heater off before) or ``"estimate"``
        (``T1, T2`` at ``t_0`` free per experiment).
    substeps
        RK4 steps per sample.
    max_iterations
        Levenberg-Marquardt iterations.
    """

    free: tuple[str, ...] = DEFAULT_FREE
    fixed: Mapping[str, float] = field(default_factory=dict)
    start: Mapping[str, float] = field(default_factory=dict)
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    initial_state: str = "zero"
    substeps: int = DEFAULT_SUBSTEPS
    max_iterations: int = 60

    def __post_init__(self) -> None:
        for key in (*self.free, *self.fixed, *self.start, *self.bounds):
            if key not in NETWORK_PARAM_NAMES:
                raise IdentificationError(
                    f"network parameter {key!r}: expected one of {', '.join(NETWORK_PARAM_NAMES)}"
                )
        both = set(self.free) & set(self.fixed)
        if both:
            raise IdentificationError(f"network parameters {sorted(both)} are both free and fixed")
        if self.initial_state not in NETWORK_INITIAL_STATES:
            raise IdentificationError(
                f"initial_state = {self.initial_state!r}: expected one of {', '.join(NETWORK_INITIAL_STATES)}"
            )


@dataclass(frozen=True)
class NetworkFitResult(ScoredFit):
    """A fitted network: the model, estimates with standard errors, and the fit's figures.

    Attributes
    ----------
    name
        Label.
    model
        The identified :class:`~thermo_casadi.model.network.NetworkModel`.
    estimated, std
        Free parameters and their standard errors (own units).
    correlation
        Correlation matrix of the free parameters (``free`` order).
    initial_states
        ``(T1 - Ta, T2 - Ta)`` at ``t_0`` per estimation experiment.
    metrics
        Estimation figures of :func:`~thermo_casadi.identify.stats.fit_metrics` (``rmse_c``,
        ``ise_c2s``, ``fit_percent``, ``aic``, ``sigma2`` ...), as for a Hammerstein fit.
    validation
        ``{"name", ...the same figures}`` per validation record.
    solver
        The LM report.
    traces
        Measured and predicted temperatures (plots).
    wall_s
        Time taken.
    status, flags, warnings, identifiability
        As in :class:`~thermo_casadi.identify.IdentificationResult`: ``at_bound``,
        ``unidentifiable`` (the SVD of the scaled Jacobian, initial states projected out),
        ``max_iterations``, ``not_converged``; the most serious is the status.
    residual_tests
        Residual auto- and cross-correlation (input: the heater voltage), estimation records.
    start
        Start values of every network parameter.
    """

    name: str
    model: NetworkModel
    estimated: dict[str, float]
    std: dict[str, float]
    correlation: np.ndarray
    initial_states: tuple[tuple[float, float], ...]
    metrics: dict[str, float]
    validation: tuple[dict[str, Any], ...]
    solver: SolverReport
    traces: tuple[Trace, ...]
    wall_s: float
    status: str = "converged"
    flags: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    identifiability: Mapping[str, Any] = field(default_factory=dict)
    residual_tests: Mapping[str, Any] = field(default_factory=dict)
    start: Mapping[str, float] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=lambda: {"input": "V", "output": "C"})

    @property
    def structure(self) -> NetworkLabel:
        """The structure's label (tables and plots)."""
        return NetworkLabel(tuple(self.estimated))

    @property
    def n_free(self) -> int:
        """Number of estimated parameters (initial states not counted)."""
        return len(self.estimated)

    def power_model(self, fan_on: bool = True) -> HammersteinModel:
        """The controllers' model: the exact linearisation in ``P`` (see :meth:`NetworkModel.power_model`)."""
        return self.model.power_model(fan_on, name=f"{self.name}_power")

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers."""
        return {
            "name": self.name,
            "structure": "network",
            "params": dict(self.model.params),
            "estimated": self.estimated,
            "std": self.std,
            "initial_states": [list(x) for x in self.initial_states],
            "metrics": self.metrics,
            "validation": list(self.validation),
            "solver": {
                "converged": self.solver.converged,
                "termination": self.solver.termination,
                "iterations": self.solver.iterations,
            },
            "power_model": self.power_model().to_dict(),
            "wall_s": self.wall_s,
        }

    def to_dict(self) -> dict[str, Any]:
        """The ``models[]`` entry of a job's ``result.json`` (the Hammerstein entry's common keys)."""
        m = self.metrics
        return {
            **self.summary(),
            "structure": {"kind": "network", "free": list(self.estimated)},
            "ise": m["ise_c2s"],
            "fit_percent": m["fit_percent"],
            "rmse_c": m["rmse_c"],
            "aic": m["aic"],
            "solver": self.solver.to_dict(with_log=True),
            "ambient_c": self.model.ambient_c,
            "dt_s": self.model.dt_s,
            "correlation": {"names": list(self.estimated), "matrix": np.asarray(self.correlation).tolist()},
            "n_samples": m["n_samples"],
            "n_estimated": self.n_free,
            "residual_tests": dict(self.residual_tests),
            "start": dict(self.start),
            **self.diagnosis_dict(),
        }


@dataclass(frozen=True)
class NetworkLabel:
    """The structure of a network fit as tables and plots name it.

    Attributes
    ----------
    free
        The estimated parameters.
    """

    free: tuple[str, ...]
    #: the heater input of the records (residual plots)
    input: str = "v"

    def label(self) -> str:
        """``two-node network, free: ...``."""
        return f"two-node network, free: {', '.join(self.free)}"


@dataclass(frozen=True)
class _Record:
    name: str
    t_s: np.ndarray
    voltage_v: np.ndarray
    fan: np.ndarray
    temperature_c: np.ndarray
    dt_s: float


def _records(datasets: Sequence[Dataset]) -> tuple[list[_Record], Film | None]:
    out, t_all, r_all = [], [], []
    for i, d in enumerate(datasets):
        e = check_dataset(d, d.path.name if d.path else str(d.meta.get("name", f"<dataset {i + 1}>")))
        fan = np.asarray(d.columns.get("fan", np.ones(len(e))), dtype=float)
        out.append(_Record(e.name, e.t_s, e.voltage_v, fan, e.temperature_c, e.dt_s))
        if e.film_ohm is not None:
            t_all.append(e.temperature_c)
            r_all.append(e.film_ohm)
    film = film_from_columns(np.concatenate(t_all), np.concatenate(r_all)) if t_all else None
    return out, film


def generic_start(power_model: HammersteinModel | None, ambient_c: float) -> dict[str, float]:
    """Start values: a chip like ``chip_network.yaml``, or one consistent with a fitted power model.

    From a power model (fan on, ``T1/P`` in C/mW) ``C1`` follows from ``b1``
    and the rest from a guess of ``C2`` (ten times ``C1``), with the fan
    factor at 1.3: the fan-on response is then the power model's, and the fit
    only has to split it.
    """
    start = {
        "C1_j_per_k": 1e-3,
        "C2_j_per_k": 1e-2,
        "G12_w_per_k": 1.5e-3,
        "G1a_w_per_k": 5e-4,
        "G2a_w_per_k": 3e-4,
        "fan_factor": 1.3,
        "ambient_c": ambient_c,
    }
    if power_model is None or power_model.structure.input != "power" or power_model.structure.m != 1:
        return start
    q = power_model.params
    if power_model.structure.n != 2 or "b2" not in q:  # the split below needs the two-pole, one-zero form
        return start
    b1, b2 = q["b1"] * MW_PER_W, q["b2"] * MW_PER_W
    c1 = 1.0 / b1
    k = b2 / b1  # g2 / c2
    g1 = c1 * (q["a1"] - k)
    for ratio in (10.0, 5.0, 20.0, 3.0, 50.0):
        c2 = ratio * c1
        g2 = k * c2
        g12_sq = g1 * g2 - q["a2"] * c1 * c2
        if g12_sq <= 0:
            continue
        g12 = math.sqrt(g12_sq)
        if g1 > g12 and g2 > g12:
            f = start["fan_factor"]
            start.update(
                C1_j_per_k=c1,
                C2_j_per_k=c2,
                G12_w_per_k=g12,
                G1a_w_per_k=(g1 - g12) / f,
                G2a_w_per_k=(g2 - g12) / f,
                ambient_c=power_model.ambient_c,
            )
            break
    return start


def fit_network(
    datasets: Sequence[Dataset] | Dataset,
    spec: NetworkSpec | None = None,
    *,
    validation: Sequence[Dataset] = (),
    start_model: HammersteinModel | None = None,
    name: str = "network",
    verbose: bool = False,
) -> NetworkFitResult:
    """Fit the two-node network to one or several experiments by output error.

    Parameters
    ----------
    datasets
        Estimation records (same sample time; ``fan`` column used when present).
    spec
        Free / fixed / bounds / start / initial states (default :class:`NetworkSpec`).
    validation
        Held-out records, simulated from ambient (or from their measured first
        temperature with ``initial_state: estimate``) and scored.
    start_model
        A fitted ``input: power`` model whose fan-on response seeds the start.
    name
        Label.
    verbose
        Print the solver's iteration log.

    Returns
    -------
    NetworkFitResult

    Raises
    ------
    IdentificationError
        On unusable data, a parameter the data cannot determine, or a fit that cannot be simulated.
    """
    t_wall = time.perf_counter()
    spec = spec or NetworkSpec()
    if isinstance(datasets, Dataset):
        datasets = [datasets]
    records, film = _records(datasets)
    dt = records[0].dt_s
    for r in records[1:]:
        if abs(r.dt_s - dt) > 0.01 * dt:
            raise IdentificationError(f"{r.name}: sample time {r.dt_s:.6g} s differs from {dt:.6g} s")
    base = {"R0_ohm": 100.0, "A": 3.9083e-3, "B": -5.775e-7}
    if film is not None:
        base = {"R0_ohm": film.r0_ohm, "A": film.a_per_c, "B": film.b_per_c2}
    ambient_guess = float(min(r.temperature_c[0] for r in records))
    start = {**base, **generic_start(start_model, ambient_guess), **dict(spec.fixed), **dict(spec.start)}
    free = list(spec.free)
    n_exp = len(records)
    x0_names = (
        [f"x0_{i + 1}_{node}" for i in range(n_exp) for node in (1, 2)]
        if spec.initial_state == "estimate"
        else []
    )
    scale = np.array([max(abs(start[k]), 1e-9) for k in free] + [10.0] * len(x0_names))
    z = ca.MX.sym("z", len(free) + len(x0_names))
    p_parts = []
    for k in NETWORK_PARAM_NAMES:
        p_parts.append(z[free.index(k)] * scale[free.index(k)] if k in free else ca.MX(float(start[k])))
    p = ca.vertcat(*p_parts)
    residuals, predictions = [], []
    for i, r in enumerate(records):
        if spec.initial_state == "estimate":
            j = len(free) + 2 * i
            x0 = ca.vertcat(z[j] * scale[j], z[j + 1] * scale[j + 1])
        else:
            x0 = ca.DM.zeros(2)
        U = ca.DM(np.vstack([r.voltage_v, r.fan]))
        X = network_simulation(dt, len(r.t_s), spec.substeps)(x0, U, p)
        yhat = p[NETWORK_PARAM_NAMES.index("ambient_c")] + ca.horzcat(x0[0], X[0, :-1]).T
        predictions.append(yhat)
        residuals.append(ca.DM(r.temperature_c) - yhat)
    res = ca.vertcat(*residuals)
    f_res = ca.Function("network_residual", [z], [res])
    f_jac = ca.Function("network_residual_jac", [z], [res, ca.jacobian(res, z)])
    f_pred = ca.Function("network_prediction", [z], predictions)

    def residual(zv: np.ndarray) -> np.ndarray:
        out = np.array(f_res(zv)).ravel()
        return out if np.all(np.isfinite(out)) else np.full(out.size, np.inf)

    def residual_jacobian(zv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r_, J = f_jac(zv)
        return np.array(r_).ravel(), np.array(J)

    lower = np.full(z.numel(), -np.inf)
    upper = np.full(z.numel(), np.inf)
    for i, k in enumerate(free):
        if k in POSITIVE or k == "G2a_w_per_k":
            lower[i] = 1e-6
        if k in spec.bounds:
            lo, hi = spec.bounds[k]
            lower[i], upper[i] = max(lower[i], lo / scale[i]), hi / scale[i]
    z0 = np.concatenate([np.array([start[k] for k in free]) / scale[: len(free)], np.zeros(len(x0_names))])
    if spec.initial_state == "estimate":
        for i, r in enumerate(records):
            rise = float(r.temperature_c[0]) - start["ambient_c"]
            z0[len(free) + 2 * i : len(free) + 2 * i + 2] = np.array([rise, 0.8 * rise]) / 10.0
    _, J0 = residual_jacobian(z0)
    dead = [k for k, col in zip(free + x0_names, J0.T, strict=True) if not np.any(np.abs(col) > 1e-12)]
    if dead:
        raise IdentificationError(
            f"not identifiable: {', '.join(dead)} do(es) not affect the output on these data"
        )
    zs, report = levenberg_marquardt(
        residual, residual_jacobian, z0, lower, upper, LMOptions(max_iterations=spec.max_iterations), verbose
    )
    r, J = residual_jacobian(zs)
    if not np.all(np.isfinite(r)):
        raise IdentificationError(f"{name}: the network fit ended at parameters that cannot be simulated")
    n = r.size
    dof = max(1, n - zs.size)
    sigma2 = float(r @ r) / dof
    J_phys = -J / scale  # d yhat / d parameter, own units
    cov, _ = covariance(J_phys, sigma2)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    values = zs * scale
    params = {k: float(start[k]) for k in NETWORK_PARAM_NAMES}
    params.update({k: float(values[i]) for i, k in enumerate(free)})
    model = NetworkModel(
        params,
        dt_s=dt,
        name=name,
        source="identified by thermo_casadi (network, output error, LM) from "
        + ", ".join(rec.name for rec in records),
        substeps=spec.substeps,
    )
    x0s = (
        tuple((float(values[len(free) + 2 * i]), float(values[len(free) + 2 * i + 1])) for i in range(n_exp))
        if spec.initial_state == "estimate"
        else tuple((0.0, 0.0) for _ in records)
    )
    preds = [np.array(y).ravel() for y in f_pred(zs)] if n_exp > 1 else [np.array(f_pred(zs)).ravel()]
    traces = [
        Trace(rec.name, "estimation", rec.t_s, rec.voltage_v, rec.temperature_c, y)
        for rec, y in zip(records, preds, strict=True)
    ]
    n_par = len(free)
    metrics = fit_metrics([rec.temperature_c for rec in records], preds, dt, zs.size)
    val_metrics, val_traces = [], []
    val_records, _ = _records(validation) if validation else ([], None)
    for rec in val_records:
        x0 = np.zeros(2)
        if spec.initial_state == "estimate":
            x0 = _steady_rise(model, float(rec.temperature_c[0]))
        yhat = model.simulate(rec.voltage_v, rec.fan, x0)
        val_metrics.append({"name": rec.name, **fit_metrics([rec.temperature_c], [yhat], rec.dt_s, n_par)})
        val_traces.append(Trace(rec.name, "validation", rec.t_s, rec.voltage_v, rec.temperature_c, yhat))
    flags, ident, warnings = _diagnose(
        J_phys, values, z0 * scale, free + x0_names, spec, report, sigma2, records
    )
    return NetworkFitResult(
        name=name,
        model=model,
        estimated={k: float(values[i]) for i, k in enumerate(free)},
        std={k: float(std[i]) for i, k in enumerate(free)},
        correlation=correlation(cov)[:n_par, :n_par],
        initial_states=x0s,
        metrics=metrics,
        validation=tuple(val_metrics),
        solver=report,
        traces=tuple(traces + val_traces),
        wall_s=time.perf_counter() - t_wall,
        status=status_of(flags),
        flags=tuple(flags),
        warnings=tuple(warnings),
        identifiability=ident,
        residual_tests=residual_tests(
            [rec.temperature_c - y for rec, y in zip(records, preds, strict=True)],
            [rec.voltage_v for rec in records],
        ),
        start={k: float(start[k]) for k in NETWORK_PARAM_NAMES},
    )


def _diagnose(
    J_phys: np.ndarray,
    values: np.ndarray,
    starts: np.ndarray,
    names: list[str],
    spec: NetworkSpec,
    report: SolverReport,
    sigma2: float,
    records: Sequence[_Record],
) -> tuple[list[str], dict, list[str]]:
    """Flags, identifiability analysis and warnings, as the Hammerstein fit's ``_diagnose``."""
    flags: list[str] = []
    warnings: list[str] = []
    ident = model_identifiability(J_phys, values, names, sigma2)
    hits = bound_hits(names, values, starts, dict(spec.bounds))
    if hits:
        flags.append("at_bound")
        warnings.append(
            f"at_bound: {', '.join(hits)} ended on a bound: the optimum lies outside the allowed region"
        )
    fans = {bool(f > 0.5) for rec in records for f in rec.fan}
    message = identifiability_message(ident, input_levels(np.concatenate([rec.voltage_v for rec in records])))
    if message:
        flags.append("unidentifiable")
        if len(fans) == 1:  # the physics of it (module docstring): one fan state fixes four coefficients
            message += (
                "; every record has the fan " + ("on" if fans.pop() else "off") + ": a record with the fan "
                "in the other state separates C1, C2, G12, G1a, G2a (or fix one of them)"
            )
        warnings.append(message)
    flags += solver_flags(report.termination, report.converged)
    return flags, ident, warnings


def _steady_rise(model: NetworkModel, t1_c: float) -> np.ndarray:
    A, b = model.linear_matrices(True)
    unit = np.linalg.solve(-A, b)
    return unit * (t1_c - model.ambient_c) / unit[0]


def plot_network_fit(result: NetworkFitResult, path: str | Path) -> Path:
    """Measured vs simulated temperature and the residual, per experiment (estimation and validation)."""
    from ..plotting import new_figure, save_figure

    traces = result.traces
    fig, axes = new_figure(2, len(traces), width=max(9.0, 6.5 * len(traces)), height=6.5, sharex=False)
    top, bottom = axes[: len(traces)], axes[len(traces) :]
    for ax, axr, tr in zip(top, bottom, traces, strict=True):
        ax.plot(tr.t_s, tr.measured_c, color="0.25", lw=1.0, label="measured")
        ax.plot(tr.t_s, tr.predicted_c, color="tab:red", lw=1.0, ls="--", label="network (simulated)")
        ise = float(np.sum(tr.residual_c**2) * (tr.t_s[1] - tr.t_s[0]))
        ax.set_title(f"{tr.role}: {tr.name} -- ISE {ise:.3g} C$^2$s")
        ax.set_ylabel("temperature (C)")
        ax.legend(loc="upper right", fontsize=8)
        axr.plot(tr.t_s, tr.residual_c, color="tab:blue", lw=0.8)
        axr.axhline(0.0, color="0.4", lw=0.8)
        axr.set_ylabel("measured - model (C)")
        axr.set_xlabel("time (s)")
        axr.sharex(ax)
    fig.suptitle(
        f"{result.name}: {result.structure.label()}  (fit {result.metrics['fit_percent']:.2f} %, "
        f"RMSE {result.metrics['rmse_c']:.3f} C)"
    )
    return save_figure(fig, path)


def write_network_outputs(result: NetworkFitResult, out_dir: str | Path, *, plots: bool = True) -> Path:
    """``network.json``, ``network_model.yaml`` and (``plots``) ``network_fit.png`` in ``out_dir``."""
    from ..serialize import write_json, write_yaml

    out = Path(out_dir)
    write_json(out / "network.json", result.summary())
    write_yaml(out / "network_model.yaml", result.model.to_dict())
    if plots:
        plot_network_fit(result, out / "network_fit.png")
    return out

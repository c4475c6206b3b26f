"""ITSE tuning of the PI against a desired second-order response (paper eqs. 22-24).

For a unit set-point step on the model's *linear* part (the linearizing law
makes the loop linear, Fig. 9b), minimise

    ITSE(kc, ti) = sum_{k=0}^{N} t_k (y_d(t_k) - yhat(t_k))^2 dt,  t_k = k dt,  N = floor(horizon / dt)

with ``y_d`` the step response of ``1 / (tau^2 s^2 + 1.414 tau s + 1)`` sampled
exactly, and ``yhat`` the sampled closed loop: the plant's exact zero-order hold
and the PI core of :mod:`.pi` (the same function the controller law calls), with
the chosen discretisation. The residuals ``sqrt(t_k dt) (y_d - yhat)`` and their
Jacobian are one CasADi function; LM (:mod:`.lm`) runs on ``log(kc), log(ti)``
(keeps both positive), IPOPT on ``kc, ti`` with positive bounds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..deprecation import renamed_method
from ..errors import ConfigError, ThermoCasadiError
from ..lm import LMOptions, levenberg_marquardt
from ..model import HammersteinModel
from ..model.discretize import augmented_norm, squarings_for, zoh
from .law import Gains
from .pi import DISCRETISATIONS, Discretisation, pi_function

#: Tight tolerances: the ITSE problem has two unknowns and a few dozen residuals.
LM_OPTIONS = LMOptions(max_iterations=100, gtol=1e-14, xtol=1e-12, ftol=1e-15)

Solver = Literal["lm", "ipopt"]
SOLVERS: tuple[str, ...] = ("lm", "ipopt")
#: Damping of the desired trajectory: 1.414 tau s, i.e. zeta = 0.707 (paper eq. 24).
DESIRED_DAMPING_COEFF = 1.414
#: DC gain of the paper's model 4 (C/V^2), the scale the default start ``kc`` is meant for.
PAPER_DC_GAIN = 7.96


class TuningError(ThermoCasadiError):
    """The ITSE problem could not be solved from the given start."""


@dataclass(frozen=True)
class TuneOptions:
    """What is tuned and how (every field is written into ``gains.json``).

    Attributes
    ----------
    tau_s
        Time constant of the desired response in s (paper: 0.2).
    dt_s
        Sample time in s (paper: 0.055).
    horizon_s
        ITSE horizon in s: samples ``t_k = k dt <= horizon_s`` (1.25 reproduces the paper).
    discretisation
        ``"before"`` or ``"after"``: when the PI integral is updated (see :mod:`.pi`).
    solver
        ``"lm"`` (our Levenberg-Marquardt) or ``"ipopt"``.
    start
        Initial ``(kc, ti_s)``.
    """

    tau_s: float = 0.2
    dt_s: float = 0.055
    horizon_s: float = 1.25
    discretisation: Discretisation = "before"
    solver: Solver = "lm"
    start: tuple[float, float] = (0.1, 0.5)

    def __post_init__(self) -> None:
        for key in ("tau_s", "dt_s", "horizon_s"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ConfigError(f"{key} = {value!r}: expected a finite number > 0")
            if not math.isfinite(value):
                raise ConfigError(f"{key} = {value!r}: expected a finite number > 0")
        if self.horizon_s < 2 * self.dt_s:
            raise ConfigError(
                f"horizon_s = {self.horizon_s!r}: expected at least two samples (>= {2 * self.dt_s:g} s)"
            )
        if self.discretisation not in DISCRETISATIONS:
            raise ConfigError(
                f"discretisation = {self.discretisation!r}: expected one of {', '.join(DISCRETISATIONS)}"
            )
        if self.solver not in SOLVERS:
            raise ConfigError(f"solver = {self.solver!r}: expected one of {', '.join(SOLVERS)}")
        if len(self.start) != 2 or not all(
            isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in self.start
        ):
            raise ConfigError(f"start = {self.start!r}: expected [kc, ti_s], both > 0")

    @property
    def n_samples(self) -> int:
        """``N``: the last sample index inside the horizon."""
        return math.floor(self.horizon_s / self.dt_s + 1e-9)


@dataclass(frozen=True)
class TuneResult:
    """Optimal gains and how they were found.

    Attributes
    ----------
    kc, ti_s
        Optimal PI gains.
    itse
        ITSE at the optimum.
    options
        The :class:`TuneOptions` used.
    model
        Name of the model tuned against.
    wall_s
        Wall time of the solve, including building the problem.
    iterations
        Solver iterations.
    converged
        Whether the solver reported success.
    """

    kc: float
    ti_s: float
    itse: float
    options: TuneOptions
    model: str
    wall_s: float
    iterations: int
    converged: bool

    @property
    def gains(self) -> Gains:
        """The optimum as :class:`~thermo_casadi.control.law.Gains`."""
        return Gains(self.kc, self.ti_s)

    as_json = renamed_method("as_json", "to_dict")

    def to_dict(self, model: Any = None) -> dict[str, Any]:
        """The ``gains.json`` mapping (``model`` replaces the name, e.g. by the full model)."""
        o = self.options
        return {
            "kc": self.kc,
            "ti_s": self.ti_s,
            "ki": self.kc / self.ti_s,
            "tau_s": o.tau_s,
            "dt_s": o.dt_s,
            "horizon_s": o.horizon_s,
            "discretisation": o.discretisation,
            "itse": self.itse,
            "model": self.model if model is None else model,
            "solver": o.solver,
            "wall_s": self.wall_s,
        }


def desired_response(tau_s: float, dt_s: float, n_samples: int) -> np.ndarray:
    """Unit-step response of ``1/(tau^2 s^2 + 1.414 tau s + 1)`` at ``t_k = k dt``, ``k = 0..N``."""
    A = np.array([[0.0, 1.0], [-1.0 / tau_s**2, -DESIRED_DAMPING_COEFF / tau_s]])
    B = np.array([0.0, 1.0 / tau_s**2])
    Ad, Bd = zoh(ca.DM(A), ca.DM(B), dt_s, squarings_for(augmented_norm(A, B, dt_s)))
    Ad, Bd = np.array(Ad), np.array(Bd).ravel()
    x = np.zeros(2)
    y = np.empty(n_samples + 1)
    for k in range(n_samples + 1):
        y[k] = x[0]
        x = Ad @ x + Bd  # a step is constant over each sample: the ZOH is exact
    return y


def linear_loop_response(
    Ad: Any, Bd: Any, kc: Any, ti: Any, dt_s: float, discretisation: Discretisation, n_samples: int
) -> list:
    """Outputs ``yhat_0 .. yhat_N`` of the unsaturated PI on ``(Ad, Bd)`` for a unit step.

    Works on numbers and on CasADi symbols (``kc``, ``ti``), so it serves both
    the optimiser and the plots.

    Parameters
    ----------
    Ad, Bd
        Discretised linear part.
    kc, ti
        PI gains (numbers or CasADi symbols).
    dt_s
        Sample time in s.
    discretisation
        ``"before"`` or ``"after"``.
    n_samples
        ``N``.

    Returns
    -------
    list
        ``N + 1`` outputs.
    """
    pi = pi_function(dt_s, discretisation)
    n = Ad.shape[0]
    x = ca.DM.zeros(n)
    z = 0
    ys = []
    for _ in range(n_samples + 1):
        y = x[n - 1]
        ys.append(y)
        q, z = pi(1 - y, z, kc, ti)
        x = ca.mtimes(ca.DM(Ad), x) + ca.DM(Bd) * q
    return ys


@lru_cache(maxsize=64)
def _itse_functions(theta: tuple, structure: Any, options_key: tuple) -> tuple[ca.Function, ca.Function]:
    tau_s, dt_s, n_samples, discretisation = options_key
    model = HammersteinModel(structure, dict(zip(structure.param_names, theta, strict=True)), dt_s=dt_s)
    Ad, Bd = model.discretise(dt_s)
    x = ca.SX.sym("x", 2)  # (kc, ti)
    ys = ca.vertcat(*linear_loop_response(Ad, Bd, x[0], x[1], dt_s, discretisation, n_samples))
    yd = desired_response(tau_s, dt_s, n_samples)
    weights = np.sqrt(np.arange(n_samples + 1) * dt_s * dt_s)
    residual = weights * (ca.DM(yd) - ys)
    res = ca.Function("itse_residual", [x], [residual, ca.jacobian(residual, x)], ["x"], ["r", "J"])
    w = ca.SX.sym("w", 2)  # log-parameters for LM
    r_w = res(ca.exp(w))[0]
    res_log = ca.Function("itse_residual_log", [w], [r_w, ca.jacobian(r_w, w)], ["w"], ["r", "J"])
    return res, res_log


def itse_residual(model: HammersteinModel, options: TuneOptions) -> ca.Function:
    """``x = (kc, ti) -> (r, J)``: weighted residuals whose squared sum is the ITSE."""
    return _functions_for(model, options)[0]


def _functions_for(model: HammersteinModel, options: TuneOptions) -> tuple[ca.Function, ca.Function]:
    key = (options.tau_s, options.dt_s, options.n_samples, options.discretisation)
    return _itse_functions(tuple(float(t) for t in model.theta), model.structure, key)


def itse(model: HammersteinModel, options: TuneOptions, kc: float, ti_s: float) -> float:
    """The ITSE of gains ``(kc, ti_s)``.

    Parameters
    ----------
    model
        Model whose linear part is tuned.
    options
        Tuning options (tau, dt, horizon, discretisation).
    kc, ti_s
        PI gains.

    Returns
    -------
    float
    """
    r = np.array(itse_residual(model, options)([kc, ti_s])[0]).ravel()
    return float(r @ r)


def tune_itse(model: HammersteinModel, options: TuneOptions | None = None) -> TuneResult:
    """Find the ITSE-optimal ``(kc, ti_s)`` for ``model``'s linear part.

    Parameters
    ----------
    model
        Hammerstein model (only its linear part matters; ``options.dt_s`` is used).
    options
        :class:`TuneOptions`.

    Returns
    -------
    TuneResult

    Raises
    ------
    TuningError
        If the solver fails or the optimum is not finite.
    """
    options = options or TuneOptions()
    if model.structure.input == "power" and options.start == TuneOptions.start:
        # the default start is in q per C of a v^2 model (DC gain ~8 C/V^2); a power model's q is
        # in mW (~0.9 C/mW): scale kc so the loop gain starts where it does for v^2, else LM finds
        # a far more aggressive local optimum that the board's one-sample delay makes oscillate
        scale = PAPER_DC_GAIN / model.dc_gain()
        options = replace(options, start=(options.start[0] * scale, options.start[1]))
    t0 = time.perf_counter()
    res, res_log = _functions_for(model, options)
    if options.solver == "lm":

        def fun(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            r, J = res_log(w)
            return np.array(r).ravel(), np.array(J)

        # the package's one LM (shared with identification), on log kc, log ti
        w, report = levenberg_marquardt(
            lambda w: fun(w)[0], fun, np.log(np.asarray(options.start, dtype=float)), options=LM_OPTIONS
        )
        kc, ti = np.exp(w)
        iterations, converged = report.iterations, report.converged
    else:
        solver = _ipopt_solver(res)
        sol = solver(x0=list(options.start), lbx=[1e-8, 1e-8], ubx=[ca.inf, ca.inf])
        stats = solver.stats()
        kc, ti = (float(v) for v in np.array(sol["x"]).ravel())
        iterations, converged = int(stats.get("iter_count", -1)), bool(stats["success"])
    wall = time.perf_counter() - t0
    value = itse(model, options, kc, ti)
    if not (math.isfinite(kc) and math.isfinite(ti) and math.isfinite(value) and kc > 0 and ti > 0):
        raise TuningError(
            f"ITSE tuning of {model.name!r} with {options.solver} from start {options.start} "
            f"did not reach finite positive gains (kc = {kc!r}, ti_s = {ti!r}); try another start"
        )
    return TuneResult(float(kc), float(ti), value, options, model.name, wall, iterations, converged)


def _ipopt_solver(res: ca.Function) -> ca.Function:
    x = ca.SX.sym("x", 2)
    r = res(x)[0]
    nlp = {"x": x, "f": ca.dot(r, r)}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12}
    return ca.nlpsol("itse_ipopt", "ipopt", nlp, opts)


@dataclass(frozen=True)
class SweepPoint:
    """One tuned point of a sweep: the options, the optimum and the loop's robustness.

    Attributes
    ----------
    result
        The tuning result.
    rise_time_s
        10-90 % rise time of the tuned linear loop's unit step response.
    overshoot
        Overshoot of that response (fraction of the step).
    margins
        :class:`~thermo_casadi.control.margins.LoopMargins` of the tuned loop.
    """

    result: TuneResult
    rise_time_s: float
    overshoot: float
    margins: Any


def step_figures(model: HammersteinModel, result: TuneResult, duration_s: float) -> tuple[float, float]:
    """``(rise_time_s, overshoot)`` of the tuned linear loop over ``duration_s``."""
    o = result.options
    n = max(2, round(duration_s / o.dt_s))
    Ad, Bd = model.discretise(o.dt_s)
    y = np.array(
        [float(v) for v in linear_loop_response(Ad, Bd, result.kc, result.ti_s, o.dt_s, o.discretisation, n)]
    )
    t = np.arange(n + 1) * o.dt_s
    rise = float(t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]) if y.max() >= 0.9 else float("nan")
    return rise, max(0.0, float(y.max() - 1.0))


def sweep(
    model: HammersteinModel, base: TuneOptions, *, taus_s: Any = None, horizons_s: Any = None
) -> list[SweepPoint]:
    """Tune for each ``tau`` (horizon scaled as ``horizon * tau / base.tau``) or each horizon.

    Each point starts from the previous optimum, so a sweep costs a few
    milliseconds per point.

    Parameters
    ----------
    model
        Model whose linear part is tuned.
    base
        Options of the sweep's other settings.
    taus_s
        Desired-response time constants to tune for (or ``None``).
    horizons_s
        ITSE horizons to tune for (or ``None``).

    Returns
    -------
    list of SweepPoint
    """
    from .margins import loop_margins

    if (taus_s is None) == (horizons_s is None):
        raise ValueError("sweep: give exactly one of taus_s or horizons_s")
    points: list[SweepPoint] = []
    start = base.start
    values = taus_s if taus_s is not None else horizons_s
    for value in values:
        if taus_s is not None:
            opts = replace(base, tau_s=float(value), horizon_s=base.horizon_s * float(value) / base.tau_s)
        else:
            opts = replace(base, horizon_s=float(value))
        opts = replace(opts, start=start)
        res = tune_itse(model, opts)
        start = (res.kc, res.ti_s)
        rise, over = step_figures(model, res, 10 * opts.tau_s)
        margins = loop_margins(model, res.kc, res.ti_s, opts.dt_s, opts.discretisation)
        points.append(SweepPoint(res, rise, over, margins))
    return points

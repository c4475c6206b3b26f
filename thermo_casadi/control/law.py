"""The controller law: ONE ``casadi.Function`` per controller.

Every controller here has the same signature::

    (setpoint [1], measurement [1], state [1], params [P]) -> (v_command [1], new_state [1], diag [6])

so the closed-loop simulator, the tuner's loop, the generated C code and the
real-time loop all evaluate the same expressions. The state is the PI integral
in the units of the PI output (``z = kc/ti * sum e dt``); there is no hidden
memory. A second function ``(setpoint, measurement, params) -> state`` gives a
bumpless start from the current temperature.

Controllers
-----------
``linearizing`` (paper Fig. 9a)
    PI on ``e = r - y`` gives a demand ``q``; it is clipped to the reachable range
    ``[0, q(u(v_max_v))]``, inverted to ``u`` (:func:`.inversion.invert_q`), turned
    into ``v = sqrt(u)`` (``input: v2``), ``v = u`` (``input: v``) or, for
    ``input: power``, the exact ``v = sqrt(P R(y) / 1000)`` with the film
    resistance ``R(y)`` the board measures now (``u_max = 1000 v_max_v^2 / R(y)``
    then depends on the temperature too; the film law is baked in;
    ``model_following`` with ``delay_samples: 1`` uses ``y`` plus the model
    copy's predicted rise until the command acts), saturated to
    ``[0, v_max_v]`` in volts, and mapped back to the ``q`` actually applied, which
    is what the anti-windup sees.
``linear_v`` (paper Fig. 12 baseline)
    The same PI acting on ``v`` directly, with the ITSE gains converted at one
    operating point: ``kc_v = kc / (dq/dv)`` at the voltage holding that temperature.
``model_following`` (our default; two degrees of freedom)
    A critically damped reference filter (time constant ``reference_tau_s``)
    shapes the set point; a copy of the model, driven by the feedforward
    ``q_ff`` that makes the *model* output follow the reference exactly
    (one-step inversion of the minimum-phase model, clipped to the heater's
    range), supplies the input; the linearizing PI acts only on the
    difference between the model copy's output and the measurement. On an
    exact model the feedback is idle and the output follows the reference;
    the slow pole/zero pair no longer leaves a tail, because the feedforward
    carries it. The state is ``integral, reference_c, reference_rate_c_per_s,
    xm1 .. xmn`` (deviations from ambient).
The paper's Fig. 11 baseline is ``linearizing`` with ``anti_windup="none"``.

Anti-windup
-----------
``conditional`` (the paper's): the integral is frozen in a sample where the
unsaturated output lies beyond a limit and the error pushes further out; the
output of that sample is the limit.
``back_calculation``: ``z += dt/Tt * (applied - demand)`` (``Tt`` defaults to ``ti``).
``none``: plain integration (winds up).

Parameter vector (``parameters="passed"``; empty when ``"baked"``)
    ``kc, ti_s, v_max_v, tt_s, ambient_c, dc_gain, p1 .. p_{m-1}`` where the
    ``p`` are the model's polynomial coefficients. The sample time and the
    structure are always baked in.

Non-finite input
    A NaN or infinite set point or measurement gives ``v = 0`` and keeps the
    integral unchanged (the host's interlocks decide what happens next).

Diagnostics
    ``error_c, demand, applied, u, saturation, integral``: the PI output before
    and after saturation (``q`` for ``linearizing``, volts for ``linear_v``),
    the heater input ``u``, ``saturation`` = +1 at the upper limit, -1 at zero,
    0 otherwise, and the new integral.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..deprecation import alias_getattr, renamed_fields, renamed_kwargs
from ..errors import ConfigError
from ..model import HammersteinModel
from ..model.film import MW_PER_W
from .inversion import DEFAULT_ITERATIONS, increasing_range, invert_q, poly_dq, poly_q
from .pi import DISCRETISATIONS, Discretisation, pi_function

ControllerKind = Literal["linearizing", "linear_v", "model_following"]
AntiWindup = Literal["conditional", "back_calculation", "none"]
ParameterMode = Literal["passed", "baked"]
KINDS: tuple[str, ...] = ("linearizing", "linear_v", "model_following")
ANTI_WINDUPS: tuple[str, ...] = ("conditional", "back_calculation", "none")
PARAMETER_MODES: tuple[str, ...] = ("passed", "baked")

BASE_PARAM_NAMES: tuple[str, ...] = ("kc", "ti_s", "v_max_v", "tt_s", "ambient_c", "dc_gain")
STATE_NAMES: tuple[str, ...] = ("integral",)
#: Extra state of ``model_following``: the reference filter and the model copy.
REFERENCE_STATE_NAMES: tuple[str, ...] = ("reference_c", "reference_rate_c_per_s")
DIAGNOSTIC_NAMES: tuple[str, ...] = ("error_c", "demand", "applied", "u", "saturation", "integral")


@dataclass(frozen=True)
class Gains:
    """PI gains ``q = kc (e + 1/ti * integral e dt)``.

    Parameters
    ----------
    kc
        Proportional gain (units of the PI output per C; ``q`` per C for the paper).
    ti_s
        Integral time in seconds; ``ki = kc / ti_s``.
    """

    kc: float
    ti_s: float

    def __post_init__(self) -> None:
        for key in ("kc", "ti_s"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ConfigError(f"gains.{key} = {value!r}: expected a finite number > 0")
            if not math.isfinite(value):
                raise ConfigError(f"gains.{key} = {value!r}: expected a finite number > 0")

    @property
    def ki(self) -> float:
        """Integral gain ``kc / ti_s`` (per second)."""
        return self.kc / self.ti_s


@dataclass(frozen=True)
class ControllerOptions:
    """How the controller is built.

    Attributes
    ----------
    kind
        ``"linearizing"`` (paper Fig. 9a) or ``"linear_v"`` (PI on v, Fig. 12 baseline).
    anti_windup
        ``"conditional"`` (paper), ``"back_calculation"`` or ``"none"`` (Fig. 11 baseline).
    discretisation
        ``"before"`` (integral updated before the output; the tuning default) or ``"after"``.
    tracking_time_s
        Back-calculation time constant ``Tt`` in s; ``None`` uses ``ti_s``.
    operating_point_c
        ``linear_v`` only: the temperature whose local gain converts the gains.
    reference_tau_s
        ``model_following`` only: time constant of the critically damped
        reference filter, in s (0.1 s: 55 -> 95 C in about 1.2 s on the paper's chip).
    delay_samples
        ``model_following`` only: samples between the measurement and the
        moment its output reaches the heater. 0: the output acts at once (the
        paper's assumption); 1: it acts from the next sample, as in our loop,
        where one "set DAC then read ADC" exchange per sample applies the
        voltage computed at the previous sample. With 1 the model copy
        predicts one sample ahead, so the delay costs no overshoot. A model
        with a dead time (``structure.delay``) adds its samples to this: the
        copy then runs as a Smith predictor through the whole delay.
    parameters
        ``"passed"``: gains and model numbers are the ``params`` input (change them
        without recompiling); ``"baked"``: constants in the function, ``params`` is empty.
    newton_iterations
        Fixed iterations of the polynomial inversion for ``m >= 3``.
    name
        Name of the CasADi function (and of the generated C symbols).
    """

    kind: ControllerKind = "linearizing"
    anti_windup: AntiWindup = "conditional"
    discretisation: Discretisation = "before"
    tracking_time_s: float | None = None
    operating_point_c: float = 55.0
    reference_tau_s: float = 0.1
    delay_samples: int = 0
    parameters: ParameterMode = "passed"
    newton_iterations: int = DEFAULT_ITERATIONS
    name: str = "thermo_pi"

    def __post_init__(self) -> None:
        for key, allowed in (
            ("kind", KINDS),
            ("anti_windup", ANTI_WINDUPS),
            ("discretisation", DISCRETISATIONS),
            ("parameters", PARAMETER_MODES),
        ):
            if getattr(self, key) not in allowed:
                raise ConfigError(f"{key} = {getattr(self, key)!r}: expected one of {', '.join(allowed)}")
        if self.tracking_time_s is not None and not (
            isinstance(self.tracking_time_s, int | float) and self.tracking_time_s > 0
        ):
            raise ConfigError(f"tracking_time_s = {self.tracking_time_s!r}: expected a number > 0 or null")
        if not (isinstance(self.reference_tau_s, int | float) and 0 < self.reference_tau_s < math.inf):
            raise ConfigError(f"reference_tau_s = {self.reference_tau_s!r}: expected a number of seconds > 0")
        if self.delay_samples not in (0, 1):
            raise ConfigError(f"delay_samples = {self.delay_samples!r}: expected 0 or 1")
        if not isinstance(self.newton_iterations, int) or self.newton_iterations < 1:
            raise ConfigError(f"newton_iterations = {self.newton_iterations!r}: expected an integer >= 1")
        if not (isinstance(self.name, str) and self.name.isidentifier() and self.name.isascii()):
            raise ConfigError(f"name = {self.name!r}: expected a C identifier (letters, digits, _)")


@renamed_fields({"v_max": "v_max_v"})
@dataclass(frozen=True)
class ControlLaw:
    """A built law: the symbolic ``casadi.Function`` plus the numbers to call it with.

    (A *law* in the vocabulary of :mod:`thermo_casadi.interfaces`; the loop
    steps it through :class:`~thermo_casadi.runtime.controllers.PiController`.)

    Attributes
    ----------
    function
        ``(setpoint, measurement, state, params) -> (v_command, new_state, diag)``.
    init_function
        ``(setpoint, measurement, params) -> state``: bumpless start (the first
        output holds the current temperature in steady state).
    params
        The vector to pass as ``params`` (empty when baked in).
    param_values
        Every parameter by name (also when baked in), see :data:`BASE_PARAM_NAMES`.
    model
        The model whose polynomial and DC gain the law uses.
    gains
        The PI gains in the law (for ``linear_v``: converted to volts per C).
    v_max_v
        Heater limit in volts.
    options
        How it was built.
    """

    function: ca.Function
    init_function: ca.Function
    params: np.ndarray
    param_values: Mapping[str, float]
    model: HammersteinModel
    gains: Gains
    v_max_v: float
    options: ControllerOptions
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def name(self) -> str:
        """Function name (also the prefix of the generated C symbols)."""
        return self.function.name()

    @property
    def dt_s(self) -> float:
        """Sample time baked into the law, in seconds."""
        return float(self.model.dt_s)

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of all parameters (the layout of ``params`` when passed)."""
        return tuple(self.param_values)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Layout of the state vector."""
        delay = self.options.delay_samples + self.model.structure.delay
        return state_names_for(self.options.kind, self.model.structure.n, delay)

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        """Layout of the diagnostics vector."""
        return DIAGNOSTIC_NAMES

    def __call__(
        self, setpoint_c: float, measurement_c: float, state: Sequence[float], params: Any = None
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """Evaluate one sample with the CasADi function (``params`` default: :attr:`params`).

        Returns
        -------
        tuple
            ``(v_command, new_state, diagnostics)``.
        """
        p = self.params if params is None else np.asarray(params, dtype=float)
        v, z, d = self.function(setpoint_c, measurement_c, ca.DM(np.asarray(state, dtype=float)), p)
        return float(v), np.array(z).ravel(), np.array(d).ravel()

    def initial_state(self, setpoint_c: float, measurement_c: float, params: Any = None) -> np.ndarray:
        """Bumpless initial state for a loop starting at ``measurement_c`` (in steady state)."""
        p = self.params if params is None else np.asarray(params, dtype=float)
        return np.array(self.init_function(setpoint_c, measurement_c, p)).ravel()


def state_names_for(kind: str, n: int, delay_samples: int = 0) -> tuple[str, ...]:
    """State layout of a controller ``kind`` on a model of order ``n``.

    ``delay_samples`` is the whole delay the model copy carries: the loop's
    plus the model's dead time; one ``q_pending`` state per sample (oldest first).
    """
    if kind == "model_following":
        names = STATE_NAMES + REFERENCE_STATE_NAMES + tuple(f"xm{i + 1}" for i in range(n))
        pending = ("q_pending", *(f"q_pending{i}" for i in range(2, delay_samples + 1)))
        return names + (pending if delay_samples else ())
    return STATE_NAMES


def _check_gains(gains: Gains | Mapping[str, float]) -> Gains:
    if isinstance(gains, Gains):
        return gains
    if isinstance(gains, Mapping) and "kc" in gains and "ti_s" in gains:
        return Gains(gains["kc"], gains["ti_s"])
    raise ConfigError(f"gains = {gains!r}: expected Gains(kc, ti_s) or a mapping with kc and ti_s")


def _u_of_v(structure_input: str, v, r_ohm=None):
    """Model input for heater voltage ``v``; ``input: power`` needs the film resistance ``r_ohm`` now."""
    if structure_input == "power":
        return MW_PER_W * v * v / r_ohm
    return v * v if structure_input == "v2" else v


def _v_of_u(structure_input: str, u, r_ohm=None):
    """Heater voltage for model input ``u``: for ``input: power`` the exact ``sqrt(P R / 1000)``."""
    if structure_input == "power":
        return ca.sqrt(ca.fmax(u, 0) * r_ohm / MW_PER_W)
    return ca.sqrt(u) if structure_input == "v2" else u


def _film_ohm(model: HammersteinModel, y):
    """The film resistance at the measured temperature ``y`` (``input: power``; else ``None``).

    The board reads the film's resistance and converts it to ``y`` with the
    same law, so ``R(y)`` is the resistance it measured.
    """
    if model.structure.input != "power":
        return None
    return ca.fmax(model.require_film().resistance(y), 1e-6)


def _check_v_max(model: HammersteinModel, v_max_v: float) -> float:
    if isinstance(v_max_v, bool) or not isinstance(v_max_v, int | float) or not (0 < v_max_v < math.inf):
        raise ConfigError(f"v_max_v = {v_max_v!r}: expected a finite number of volts > 0")
    _, _, p = model.structure.split(model.theta)
    # power: the most the heater can deliver is at the film's lowest resistance (0 C)
    r_low = model.require_film().r0_ohm if model.structure.input == "power" else None
    u_max = float(_u_of_v(model.structure.input, float(v_max_v), r_low))
    u_top = increasing_range([float(c) for c in p])
    if u_max >= u_top:
        raise ConfigError(
            f"v_max_v = {v_max_v!r}: u = {u_max:.4g} lies beyond u = {u_top:.4g}, where the polynomial "
            f"of model {model.name!r} stops increasing and cannot be inverted; lower v_max_v"
        )
    dc = model.dc_gain()
    if not (math.isfinite(dc) and dc > 0):
        raise ConfigError(f"model {model.name!r}: DC gain {dc!r} must be finite and > 0 for the PI law")
    return float(v_max_v)


def _reference_step(tau, dt: float, ref, target):
    """Exact ZOH step of the critically damped filter ``1 / (tau s + 1)^2`` (tau may be symbolic)."""
    h = dt / tau
    decay = ca.exp(-h)
    pos, rate = ref[0], ref[1]
    err = pos - target
    pos_next = target + decay * ((1 + h) * err + dt * rate)
    rate_next = decay * (-h / tau * err + (1 - h) * rate)
    return ca.vertcat(pos_next, rate_next)


#: A sampled model zero below this makes a one-sample inversion ring (:func:`feedforward_horizon`).
RINGING_ZERO = -0.5


def feedforward_horizon(model: HammersteinModel) -> int:
    """Samples over which ``model_following``'s feedforward holds its input to reach the reference.

    One sample inverts the sampled model exactly, and so cancels its zeros. A
    model without a continuous zero (relative degree 2, the TCLab's heater and
    sensor) sampled much faster than its time constants has a sampling zero
    near -1 (-0.98 on the TCLab at 1 s): cancelling it makes the input ring
    at half the sample rate, 0 % / 100 % for minutes while the output looks
    smooth. Holding the input over 2 samples does not cancel it. The paper's
    models (a zero near +1, or a zero-less model 1 whose sampling zero is at
    -0.11) keep the one-sample inversion.

    Returns
    -------
    int
        2 when the sampled model's zero lies below :data:`RINGING_ZERO`, else 1.
    """
    Ad, Bd = (np.asarray(a, dtype=float) for a in model.discretise())
    n = model.structure.n
    c = np.eye(1, n, n - 1)
    # SISO: C (zI - A)^-1 B = (det(zI - A + B C) - det(zI - A)) / det(zI - A)
    numerator = np.trim_zeros(np.poly(Ad - Bd.reshape(n, 1) @ c) - np.poly(Ad), "f")
    zeros = np.roots(numerator) if numerator.size > 1 else np.zeros(0)
    return 2 if np.any(zeros.real < RINGING_ZERO) else 1


def _model_copy(model: HammersteinModel, delay: int, z, r, ambient, tau, q_max) -> tuple:
    """Reference filter and model copy of ``model_following`` (a Smith predictor when ``delay > 0``).

    ``z`` is the whole state ``[integral, reference (2), xm (n), q_pending (delay)]``;
    ``delay`` counts every sample between the law's output and the moment it
    reaches the model's linear part: the loop's ``delay_samples`` plus the
    model's dead time. Returns ``(q_ff, y_model_c, copy_next)``: the
    feedforward that puts the model copy's output on the reference at the
    first sample it can affect (clipped to ``[0, q_max]``), the copy's
    current output in C (the *delayed* model output, compared with the
    measurement), and the next reference and copy states (everything but the
    integral).
    """
    Ad, Bd = (ca.DM(a) for a in model.discretise())
    n = model.structure.n
    ref, xm = z[1:3], z[3 : 3 + n]
    pending = [z[3 + n + i] for i in range(delay)]  # oldest first
    ref_next = _reference_step(tau, model.dt_s, ref, r - ambient)
    x_start, aim = xm, ref_next
    for q_old in pending:  # the copy when the new input starts to act, and the reference then
        x_start = ca.mtimes(Ad, x_start) + Bd * q_old
        aim = _reference_step(tau, model.dt_s, aim, r - ambient)
    # the input held over `horizon` samples puts the copy on the reference at the last of them
    horizon = feedforward_horizon(model)
    free, gain = ca.mtimes(Ad, x_start), Bd  # where the copy goes with q = 0, and per unit of q
    for _ in range(horizon - 1):
        free, gain = ca.mtimes(Ad, free), ca.mtimes(Ad, gain) + Bd
        aim = _reference_step(tau, model.dt_s, aim, r - ambient)
    q_ff = (aim[0] - free[n - 1]) / float(gain[n - 1])  # C Bd = b1 dt + ... > 0 for a zero
    q_ff = ca.fmin(ca.fmax(q_ff, 0), q_max)
    if delay:  # the copy steps with the oldest command in flight; q_ff joins the queue
        x_next = ca.mtimes(Ad, xm) + Bd * pending[0]
        copy_next = ca.vertcat(ref_next, x_next, *pending[1:], q_ff)
    else:
        copy_next = ca.vertcat(ref_next, free + Bd * q_ff)
    return q_ff, xm[n - 1] + ambient, copy_next


def _acting_temperature(model: HammersteinModel, options: ControllerOptions, y, z):
    """Film temperature whose resistance turns the power demand into volts.

    The measured one, unless ``model_following`` compensates a one-sample
    delay: then the command acts from the next sample, and during fast
    heating the film is several degrees hotter by then (2 % of resistance at
    85 C/s), so the law uses the measurement plus the model copy's predicted
    rise until the command starts to act.
    """
    if model.structure.input != "power" or options.kind != "model_following" or not options.delay_samples:
        return y
    Ad, Bd = (ca.DM(a) for a in model.discretise())
    n = model.structure.n
    xm = z[3 : 3 + n]
    x_start = ca.mtimes(Ad, xm) + Bd * z[3 + n]
    return y + (x_start[n - 1] - xm[n - 1])


def _law(model: HammersteinModel, options: ControllerOptions, r, y, z, P) -> tuple:
    """Symbolic law: returns ``(v, z_next, diag)`` as SX expressions."""
    structure = model.structure
    kc, ti, vmax, tt, ambient = P[0], P[1], P[2], P[3], P[4]
    p = [P[6 + i] for i in range(structure.m - 1)]
    following = options.kind == "model_following"
    linearizing = options.kind in ("linearizing", "model_following")
    r_now = _film_ohm(model, _acting_temperature(model, options, y, z))
    u_max = _u_of_v(structure.input, vmax, r_now)
    upper = poly_q(u_max, p) if linearizing else vmax
    e = r - y
    zi = z[0]
    if following:
        # the PI only closes the gap between the model copy and the chip
        q_ff, y_model, copy_next = _model_copy(
            model, options.delay_samples + structure.delay, z, r, ambient, P[6 + structure.m - 1], upper
        )
        e_pi = y_model - y
    else:
        q_ff, e_pi = 0, e
    pi_out, z_cand = pi_function(model.dt_s, options.discretisation)(e_pi, zi, kc, ti)
    demand = q_ff + pi_out
    if options.anti_windup == "conditional":
        winding = ca.logic_or(ca.logic_and(demand > upper, e_pi > 0), ca.logic_and(demand < 0, e_pi < 0))
        # the output still uses this sample's demand (it sits at the limit);
        # only the integral is frozen, so the loop leaves saturation promptly
        z_next = ca.if_else(winding, zi, z_cand)
    clipped = ca.fmin(ca.fmax(demand, 0), upper)
    if linearizing:
        u = invert_q(clipped, p, u_max, options.newton_iterations)
        v = _v_of_u(structure.input, u, r_now)
    else:
        v = clipped
    v = ca.fmin(ca.fmax(v, 0), vmax)  # the saturation in volts ...
    u = _u_of_v(structure.input, v, r_now)
    applied = poly_q(u, p) if linearizing else v  # ... mapped back to what the PI drives
    if options.anti_windup == "back_calculation":
        z_next = z_cand + model.dt_s / tt * (applied - demand)
    elif options.anti_windup == "none":
        z_next = z_cand
    saturation = ca.if_else(demand > upper, 1, 0) - ca.if_else(demand < 0, 1, 0)
    # fail safe on a non-finite set point or measurement: heater off, state held
    finite = ca.logic_and(e == e, ca.fabs(e) < ca.inf)
    v = ca.if_else(finite, v, 0)
    z_next = ca.if_else(finite, z_next, zi)
    diag = ca.vertcat(e, demand, applied, u, saturation, z_next)
    if following:
        state_next = ca.if_else(finite, ca.vertcat(z_next, copy_next), z)
        return v, state_next, diag
    return v, z_next, diag


def _init(model: HammersteinModel, options: ControllerOptions, r, y, P):
    """Symbolic bumpless initial state: the first output holds ``y`` in steady state."""
    structure = model.structure
    kc, ti, vmax = P[0], P[1], P[2]
    ambient, dc = P[4], P[5]
    p = [P[6 + i] for i in range(structure.m - 1)]
    r_now = _film_ohm(model, y)
    u_max = _u_of_v(structure.input, vmax, r_now)
    q_max = poly_q(u_max, p)
    q_ss = ca.fmin(ca.fmax((y - ambient) / dc, 0), q_max)
    if options.kind == "model_following":
        # reference and model copy at rest at the measured temperature; PI idle
        Ad, Bd = model.discretise()
        x_unit = np.linalg.solve(np.eye(structure.n) - Ad, Bd.ravel())  # steady state per unit q
        pending = [q_ss] * (options.delay_samples + structure.delay)
        return ca.vertcat(0, y - ambient, 0, ca.DM(x_unit) * q_ss, *pending)
    if options.kind == "linearizing":
        target = q_ss
    else:
        target = _v_of_u(structure.input, invert_q(q_ss, p, u_max, options.newton_iterations), r_now)
    e = r - y
    z0 = target - kc * e
    if options.discretisation == "before":
        z0 = z0 - kc / ti * model.dt_s * e
    return z0


@renamed_kwargs({"v_max": "v_max_v"})
def build_controller(
    model: HammersteinModel,
    gains: Gains | Mapping[str, float],
    v_max_v: float,
    options: ControllerOptions | None = None,
) -> ControlLaw:
    """Build a controller (the law as one CasADi function) for ``model``.

    Parameters
    ----------
    model
        Hammerstein model; its polynomial is inverted and its DC gain, ambient
        and ``dt_s`` are used (``dt_s`` is the controller's sample time).
    gains
        ITSE gains in the ``q`` domain (``Gains`` or ``{"kc", "ti_s"}``). For
        ``kind="linear_v"`` they are converted at ``options.operating_point_c``.
    v_max_v
        Heater voltage limit in volts; must lie where the polynomial increases.
    options
        :class:`ControllerOptions` (default: linearizing, conditional anti-windup,
        integral updated before the output, parameters passed).

    Returns
    -------
    ControlLaw

    Raises
    ------
    ConfigError
        For gains, ``v_max_v`` or options a user can fix.
    """
    options = options or ControllerOptions()
    gains = _check_gains(gains)
    v_max_v = _check_v_max(model, v_max_v)
    structure = model.structure
    _, _, p = structure.split(model.theta)
    p = [float(c) for c in p]
    if options.kind == "linear_v":
        q_op = (options.operating_point_c - model.ambient_c) / model.dc_gain()
        u_op = float(ca.DM(invert_q(ca.SX(max(q_op, 0.0)), p, 1e6, options.newton_iterations)))
        if structure.input == "power":  # P = 1000 v^2 / R(T_op): dP/dv = 2000 v / R
            r_op = model.require_film().resistance(options.operating_point_c)
            v_op = math.sqrt(u_op * r_op / MW_PER_W)
            du_dv = 2 * MW_PER_W * v_op / r_op
        else:
            v_op = math.sqrt(u_op) if structure.input == "v2" else u_op
            du_dv = 2 * v_op if structure.input == "v2" else 1.0
        local = float(poly_dq(u_op, p)) * du_dv  # dq/dv
        if not local > 0:
            raise ConfigError(
                f"operating_point_c = {options.operating_point_c!r}: the model has no local gain there "
                f"(dq/dv = {local:g}); choose a temperature above ambient {model.ambient_c:g} C"
            )
        gains = Gains(gains.kc / local, gains.ti_s)
    tt = options.tracking_time_s if options.tracking_time_s is not None else gains.ti_s
    values = {
        "kc": gains.kc,
        "ti_s": gains.ti_s,
        "v_max_v": v_max_v,
        "tt_s": float(tt),
        "ambient_c": float(model.ambient_c),
        "dc_gain": float(model.dc_gain()),
    }
    values.update({f"p{i + 1}": c for i, c in enumerate(p)})
    if options.kind == "model_following":
        values["reference_tau_s"] = float(options.reference_tau_s)
    P = ca.SX.sym("params", len(values))
    r, y = ca.SX.sym("setpoint"), ca.SX.sym("measurement")
    z = ca.SX.sym(
        "state", len(state_names_for(options.kind, structure.n, options.delay_samples + structure.delay))
    )
    v, z_next, diag = _law(model, options, r, y, z, P)
    z0 = _init(model, options, r, y, P)
    P_in = P
    if options.parameters == "baked":
        numbers = ca.DM(list(values.values()))
        v, z_next, diag, z0 = ca.substitute([v, z_next, diag, z0], [P], [numbers])
        P_in = ca.SX.sym("params", 0)
    function = ca.Function(
        options.name,
        [r, y, z, P_in],
        [v, z_next, diag],
        ["setpoint", "measurement", "state", "params"],
        ["v_command", "new_state", "diagnostics"],
    )
    init_function = ca.Function(
        f"{options.name}_init",
        [r, y, P_in],
        [z0],
        ["setpoint", "measurement", "params"],
        ["state"],
    )
    params = np.array(list(values.values())) if options.parameters == "passed" else np.zeros(0)
    params.setflags(write=False)
    return ControlLaw(function, init_function, params, values, model, gains, v_max_v, options)


@renamed_kwargs({"v_max": "v_max_v"})
def linearizing_pi(
    model: HammersteinModel, gains: Gains | Mapping[str, float], v_max_v: float, **options: Any
) -> ControlLaw:
    """The paper's linearizing PI (Fig. 9a).

    Parameters
    ----------
    model
        Model whose polynomial is inverted.
    gains
        ITSE gains (``Gains`` or ``{"kc", "ti_s"}``).
    v_max_v
        Heater limit in V.
    **options
        Further :class:`ControllerOptions` fields (``anti_windup``, ``discretisation`` ...).

    Returns
    -------
    ControlLaw
    """
    return build_controller(model, gains, v_max_v, ControllerOptions(kind="linearizing", **options))


@renamed_kwargs({"v_max": "v_max_v"})
def linear_pi_on_v(
    model: HammersteinModel,
    gains: Gains | Mapping[str, float],
    v_max_v: float,
    operating_point_c: float = 55.0,
    **options: Any,
) -> ControlLaw:
    """Baseline of Fig. 12: a PI on ``v`` tuned at one operating point.

    Parameters
    ----------
    model
        Model whose local gain converts the gains.
    gains
        ITSE gains in the q domain.
    v_max_v
        Heater limit in V.
    operating_point_c
        Temperature the gains are converted at (default 55 C).
    **options
        Further :class:`ControllerOptions` fields.

    Returns
    -------
    ControlLaw
    """
    return build_controller(
        model,
        gains,
        v_max_v,
        ControllerOptions(kind="linear_v", operating_point_c=operating_point_c, **options),
    )


@renamed_kwargs({"v_max": "v_max_v"})
def model_following_pi(
    model: HammersteinModel,
    gains: Gains | Mapping[str, float],
    v_max_v: float,
    reference_tau_s: float = 0.1,
    **options: Any,
) -> ControlLaw:
    """Our default: reference filter + model-inverse feedforward + linearizing PI on the model error.

    Parameters
    ----------
    model
        The model copied inside the law.
    gains
        ITSE gains of the feedback PI.
    v_max_v
        Heater limit in V.
    reference_tau_s
        Time constant of the critically damped reference, in s.
    **options
        Further :class:`ControllerOptions` fields (``delay_samples`` ...).

    Returns
    -------
    ControlLaw
    """
    return build_controller(
        model,
        gains,
        v_max_v,
        ControllerOptions(kind="model_following", reference_tau_s=reference_tau_s, **options),
    )


__getattr__ = alias_getattr(
    __name__, {"Controller": ("thermo_casadi.control.law.ControlLaw", lambda: ControlLaw)}
)

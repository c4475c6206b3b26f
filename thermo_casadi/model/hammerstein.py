"""The Hammerstein model as a frozen value object, with simulation and analysis.

Output convention: the model predicts temperature in degrees Celsius as
``y = C x + ambient_c``. The linear part describes the rise *above* a baseline
``ambient_c`` (the temperature the chip settles at with the heater off), so a
model identified on one day can be re-used when the room is warmer by changing
one number, and steady states are ``ambient_c + dc_gain * q``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..errors import ConfigError
from .discretize import augmented_norm, squarings_for
from .film import Film
from .simulate import discretisation_function, simulation_function, steady_state_function
from .structure import Structure

InitialState = Literal["zero", "steady"]


def check_params(structure: Structure, params: Mapping[str, Any], where: str = "params") -> dict:
    """Validate a parameter mapping against a structure and return it as floats.

    ``zero: false`` structures may list their fixed ``b1 .. b_{n-1}`` only as 0.

    Raises
    ------
    ConfigError
        Naming ``where`` (e.g. ``file: params``), the key and the value.
    """
    if not isinstance(params, Mapping):
        raise ConfigError(f"{where} = {params!r}: expected a mapping of parameter names to numbers")
    expected = structure.param_names
    missing = [k for k in expected if k not in params]
    extra = [k for k in params if k not in expected and k not in structure.fixed_zero_names]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if extra:
            parts.append(f"unexpected {', '.join(map(str, extra))}")
        raise ConfigError(
            f"{where}: {'; '.join(parts)} -- structure ({structure.label()}) has "
            f"{structure.n_params} parameters: {', '.join(expected)}"
        )
    out: dict[str, float] = {}
    for key in expected:
        value = params[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError(f"{where}.{key} = {value!r}: expected a finite number")
        out[key] = float(value)
    for key in structure.fixed_zero_names:
        if key in params and params[key] != 0:
            raise ConfigError(
                f"{where}.{key} = {params[key]!r}: fixed at 0 by "
                + ("'zero: false'" if structure.zeros == 0 else f"'zeros: {structure.zeros}'")
                + "; remove it or set structure.zero: true"
            )
    return out


@dataclass(frozen=True)
class SimulationResult:
    """Samples of a simulation on the grid ``t_k = k * dt``.

    Attributes
    ----------
    t_s
        Sample times, shape ``(N,)``.
    voltage_v
        Heater voltage held over each sample, shape ``(N,)``.
    q
        Polynomial output ``q(u(v_{k-d}))`` that reaches the linear part at
        each sample (``d``: the structure's delay), shape ``(N,)``.
    temperature_c
        Model output ``C x_k + ambient_c`` at each sample, shape ``(N,)``.
    states
        States ``x_0 .. x_N``, shape ``(N + 1, n)`` (one more than samples).
    """

    t_s: np.ndarray
    voltage_v: np.ndarray
    q: np.ndarray
    temperature_c: np.ndarray
    states: np.ndarray


@dataclass(frozen=True)
class HammersteinModel:
    """A continuous-time Hammerstein model of a thermal microsystem.

    Parameters
    ----------
    structure
        Orders and options, see :class:`Structure`.
    params
        Parameter values by name (``a1.., b1.., p1..``), exactly the structure's.
    ambient_c
        Baseline of the output in C: the temperature with the heater off.
    dt_s
        Sample time used for discretisation and simulation, in seconds.
    name
        Short identifier.
    source
        Free text: where the numbers came from.
    film
        The heater film's resistance law; required for ``input: power`` (the
        controller turns a power demand into ``v = sqrt(P R(T) / 1000)``).
    input_channel
        The input it was made with, ``{"column": "heater1_pct", "unit": "%"}`` (identified
        from a TCLab's dataset); ``None``: the DAQ board's heater voltage ``voltage_v`` in V.
    """

    structure: Structure
    params: Mapping[str, float]
    ambient_c: float = 25.0
    dt_s: float = 0.055
    name: str = "model"
    source: str = ""
    film: Film | None = None
    input_channel: Mapping[str, str] | None = None
    _theta: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        checked = check_params(self.structure, self.params)
        object.__setattr__(self, "params", MappingProxyType(checked))
        theta = np.array([checked[k] for k in self.structure.param_names])
        theta.setflags(write=False)
        object.__setattr__(self, "_theta", theta)
        for key in ("ambient_c", "dt_s"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{key} = {value!r}: expected a finite number")
        if not math.isfinite(self.ambient_c):
            raise ConfigError(f"ambient_c = {self.ambient_c!r}: expected a finite number")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ConfigError(f"dt_s = {self.dt_s!r}: expected a finite number > 0")

    # -- construction -----------------------------------------------------
    @classmethod
    def from_theta(cls, structure: Structure, theta: Sequence[float], **kwargs: Any) -> HammersteinModel:
        """Build a model from a parameter vector in ``structure.param_names`` order."""
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != structure.n_params:
            raise ValueError(
                f"inconsistent parameter vector: expected {structure.n_params} values "
                f"({', '.join(structure.param_names)}), received {theta.size}"
            )
        return cls(structure, dict(zip(structure.param_names, theta.tolist(), strict=True)), **kwargs)

    def replace(self, **changes: Any) -> HammersteinModel:
        """A copy with some fields changed (``params``, ``ambient_c``, ``dt_s``, ...)."""
        return replace(self, **changes)

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector in ``structure.param_names`` order (read-only)."""
        return self._theta

    def require_film(self) -> Film:
        """The film law of an ``input: power`` model.

        Raises
        ------
        ConfigError
            If the model has none (its YAML needs ``film: {r0_ohm, a_per_c, b_per_c2}``).
        """
        if self.film is None:
            raise ConfigError(
                f"model {self.name!r}: input: power needs the film's resistance law "
                "(film: {r0_ohm, a_per_c, b_per_c2}) to turn a power into a heater voltage"
            )
        return self.film

    # -- numbers of the linear part -----------------------------------------
    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Numeric observer-canonical ``(A, B, C)``."""
        A, B, C = self.structure.state_space(ca.DM(self._theta))
        return np.array(ca.DM(A)), np.array(ca.DM(B)), np.array(C)

    @property
    def squarings(self) -> int:
        """Squarings the exact ZOH needs at this model's ``dt_s``."""
        A, B, _ = self.state_space()
        return squarings_for(augmented_norm(A, B, self.dt_s))

    def discretise(self, dt_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold ``(Ad, Bd)`` at ``dt_s`` (default: the model's)."""
        dt = self.dt_s if dt_s is None else float(dt_s)
        A, B, _ = self.state_space()
        s = squarings_for(augmented_norm(A, B, dt))
        Ad, Bd = discretisation_function(self.structure, dt, s)(self._theta)
        return np.array(Ad), np.array(Bd)

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of ``y(s)/q(s)``, highest power first, ``den[0] == 1``."""
        a, b, _ = self.structure.split(self._theta)
        return np.array([float(x) for x in b]), np.array([1.0, *map(float, a)])

    def poles(self) -> np.ndarray:
        """Poles of the linear part in 1/s (sorted, slowest first)."""
        p = np.roots(self.transfer_function()[1])
        return p[np.argsort(-p.real)]

    def zeros(self) -> np.ndarray:
        """Finite zeros of the linear part in 1/s."""
        num = np.trim_zeros(self.transfer_function()[0], "f")
        return np.roots(num) if num.size > 1 else np.array([])

    def dc_gain(self) -> float:
        """Steady-state gain ``bn / an`` from q to temperature, C per unit q."""
        num, den = self.transfer_function()
        if den[-1] == 0:
            return math.inf
        return float(num[-1] / den[-1])

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Partial fractions ``G(s) = sum r_i / (s - p_i)``: ``(poles, residues)``.

        Valid for distinct poles; ``r_i / -p_i`` is the share of mode ``i`` in
        the DC gain (for the paper's model 4: a fast 3.65 and a slow 4.31 C/V^2).
        """
        num, den = self.transfer_function()
        poles = self.poles()
        dden = np.polyder(den)
        residues = np.polyval(num, poles) / np.polyval(dden, poles)
        return poles, residues

    # -- the static nonlinearity ---------------------------------------------
    def q_of_v(self, v: Any) -> np.ndarray:
        """``q(u(v))`` for drives ``v`` (element-wise): voltages, or powers in mW for ``input: power``."""
        v = np.asarray(v, dtype=float)
        return np.asarray(self.structure.q_of_u(self.structure.u_of_v(v), self._theta), dtype=float)

    def steady_temperature(self, v: float) -> float:
        """Steady-state temperature in C for a constant heater voltage ``v``."""
        return self.ambient_c + self.dc_gain() * float(self.q_of_v(v))

    def steady_state(self, v: float) -> np.ndarray:
        """Equilibrium state for a constant heater voltage ``v``."""
        return np.array(steady_state_function(self.structure)(self._theta, v)).ravel()

    # -- simulation ----------------------------------------------------------
    def simulate(
        self, voltage_v: Sequence[float] | np.ndarray, x0: InitialState | Sequence[float] = "steady"
    ) -> SimulationResult:
        """Simulate a sequence of heater voltages held over one sample each.

        Parameters
        ----------
        voltage_v
            Voltages ``v_0 .. v_{N-1}``.
        x0
            ``"steady"``: the steady state of ``v_0`` (default); ``"zero"``:
            at ambient; or an explicit state vector of length ``n``. With a
            ``delay`` of ``d`` samples, ``v_0`` is taken as held for the ``d``
            samples before ``t_0``.

        Returns
        -------
        SimulationResult
        """
        v = np.asarray(voltage_v, dtype=float).ravel()
        if v.size == 0:
            raise ValueError("voltage_v is empty: need at least one sample")
        if not np.all(np.isfinite(v)):
            raise ValueError("voltage_v contains NaN or infinite values")
        x_init = self._initial_state(x0, v[0])
        # the whole delay is a shift of the row; a fractional part is in the discretisation
        f = simulation_function(replace(self.structure, delay=0), float(self.dt_s), self.squarings, v.size)
        # the dead time: the linear part sees v_{k-d}, with v_0 held before t_0
        y, x, q = f(self._theta, x_init, self.structure.delayed(v).reshape(1, -1))
        return SimulationResult(
            t_s=np.arange(v.size) * self.dt_s,
            voltage_v=v,
            q=np.array(q).ravel(),
            temperature_c=np.array(y).ravel() + self.ambient_c,
            states=np.array(x).T,
        )

    def step_response(
        self, v0: float, v1: float, duration_s: float, step_at_s: float = 1.0
    ) -> SimulationResult:
        """Voltage step ``v0 -> v1`` at ``step_at_s`` from the steady state of ``v0``."""
        n = max(2, round(duration_s / self.dt_s))
        k_step = min(n - 1, max(0, round(step_at_s / self.dt_s)))
        v = np.full(n, float(v1))
        v[:k_step] = v0
        return self.simulate(v, x0=self.steady_state(v0))

    def _initial_state(self, x0: InitialState | Sequence[float], v0: float) -> np.ndarray:
        if isinstance(x0, str):
            if x0 == "steady":
                return self.steady_state(v0)
            if x0 == "zero":
                return np.zeros(self.structure.n)
            raise ValueError(f"x0 = {x0!r}: expected 'steady', 'zero' or a state vector")
        x = np.asarray(x0, dtype=float).ravel()
        if x.size != self.structure.n:
            raise ValueError(
                f"inconsistent initial state: expected {self.structure.n} values, received {x.size}"
            )
        return x

    # -- YAML form -------------------------------------------------------------
    # -- interop (python-control, scipy.signal; optional) ---------------------------
    def to_control(self, *, form: Literal["ss", "tf"] = "ss", discrete: bool = False) -> Any:
        """The linear part as a python-control system (see :func:`.interop.to_control`).

        Parameters
        ----------
        form
            ``"ss"`` (``StateSpace``) or ``"tf"`` (``TransferFunction``).
        discrete
            ZOH-discretised at :attr:`dt_s` (with the delay) instead of continuous.

        Returns
        -------
        control.StateSpace or control.TransferFunction
            Input ``q``, output ``temperature_rise_c``: the input nonlinearity
            ``q(u(v))`` and ``ambient_c`` are not carried.
        """
        from .interop import to_control

        return to_control(self, form=form, discrete=discrete)

    def to_scipy(self, *, discrete: bool = False) -> Any:
        """The linear part as a ``scipy.signal.StateSpace`` (see :func:`.interop.to_scipy`).

        Parameters
        ----------
        discrete
            ZOH-discretised at :attr:`dt_s` (with the delay) instead of continuous.

        Returns
        -------
        scipy.signal.StateSpace
        """
        from .interop import to_scipy

        return to_scipy(self, discrete=discrete)

    @classmethod
    def from_control(
        cls,
        sys: Any,
        *,
        input: Literal["v2", "v"] = "v2",
        p: Sequence[float] = (),
        ambient_c: float = 25.0,
        dt_s: float = 0.055,
        name: str | None = None,
        source: str = "python-control",
    ) -> HammersteinModel:
        """A model whose linear part is the continuous SISO python-control system ``sys``.

        Parameters
        ----------
        sys
            A continuous-time, strictly proper SISO ``control.StateSpace`` or
            ``control.TransferFunction`` from ``q`` to the temperature rise.
        input
            The model input: ``v2`` (``u = v^2``) or ``v`` (not carried by ``sys``).
        p
            Coefficients ``p1 .. p_{m-1}`` of the input polynomial (not carried by ``sys``).
        ambient_c, dt_s
            The output baseline and the sample time.
        name
            Model name (default: the system's).
        source
            Where the numbers came from.

        Returns
        -------
        HammersteinModel

        Raises
        ------
        ConfigError
            A discrete, MIMO or not strictly proper system (see
            :func:`.interop.linear_part_from_control`).
        MissingDependency
            Without python-control.
        """
        from .interop import linear_part_from_control

        structure, params, label = linear_part_from_control(sys, input=input, p=p)
        return cls(structure, params, ambient_c=ambient_c, dt_s=dt_s, name=name or label, source=source)

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping (see ``docs/file-formats.md``)."""
        out: dict[str, Any] = {
            "name": self.name,
            "source": self.source,
            "structure": self.structure.to_dict(),
            "params": dict(self.params),
            "ambient_c": float(self.ambient_c),
            "dt_s": float(self.dt_s),
        }
        if self.film is not None:
            out["film"] = self.film.as_dict()
        if self.input_channel is not None:
            out["input_channel"] = dict(self.input_channel)
        return out

    @property
    def input_unit(self) -> str:
        """The unit of the input it was made with (``V`` unless :attr:`input_channel` says)."""
        return str((self.input_channel or {}).get("unit", "V"))

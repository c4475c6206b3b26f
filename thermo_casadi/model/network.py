"""The gray-box two-node thermal network as a CasADi model (``structure: network``).

::

    C1 dT1/dt = P - G12 (T1 - T2) - f G1a (T1 - Ta)      node 1: membrane with the Pt film
    C2 dT2/dt = G12 (T1 - T2) - f G2a (T2 - Ta)          node 2: chamber, liquid and frame
    P = v^2 / R(T1),  R(T) = R0 (1 + A T + B T^2),       f = fan_factor with the fan on, else 1

The input is the heater voltage and the fan state; the output is the film
temperature ``T1`` (what the board measures). The ODE is nonlinear (``R``
depends on ``T1``); one sample is a CasADi integrator -- fixed-step RK4 with
``substeps`` steps per sample (the simulated plant's scheme, coarser) -- and
a record is that step repeated with ``mapaccum``, so the prediction-error
problem and its exact Jacobian are CasADi expressions (MATLAB's ``nlgreyest``
is the anchor: parameters with bounds and fixed/free flags, several
experiments, initial states).

With the fan state fixed the network is *linear in the power*, so
:meth:`NetworkModel.power_model` is its exact linearisation along any
reference: a Hammerstein model with ``input: power`` (n = 2, m = 1), which the
controllers, the tuner and the MPC use.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigError
from .film import MW_PER_W, Film
from .hammerstein import HammersteinModel
from .structure import Structure

#: Parameters of the network, in the order of the parameter vector.
NETWORK_PARAM_NAMES: tuple[str, ...] = (
    "C1_j_per_k",
    "C2_j_per_k",
    "G12_w_per_k",
    "G1a_w_per_k",
    "G2a_w_per_k",
    "fan_factor",
    "R0_ohm",
    "A",
    "B",
    "ambient_c",
)
#: Parameters that must be positive (bounded away from zero in a fit).
POSITIVE = ("C1_j_per_k", "C2_j_per_k", "G12_w_per_k", "G1a_w_per_k", "fan_factor", "R0_ohm", "A")
#: RK4 steps per sample: 4 at 55 ms (13.75 ms; the fast pole is ~ -2.5 1/s, so h |lambda| ~ 0.034 and
#: RK4's error is ~1e-9 of the step, far below the sensor noise; the simulated plant takes 5 ms steps).
DEFAULT_SUBSTEPS = 4


def network_rhs(x, v, fan, p):
    """``d(dT)/dt`` of the rises ``x = (T1 - Ta, T2 - Ta)`` (CasADi or numbers).

    Parameters
    ----------
    x
        Temperature rises of node 1 and node 2.
    v, fan
        Heater voltage and fan state (0 or 1).
    p
        Parameter vector in :data:`NETWORK_PARAM_NAMES` order.
    """
    c1, c2, g12, g1a, g2a, ff, r0, a, b, ta = (p[i] for i in range(10))
    f = 1 + fan * (ff - 1)
    t1 = x[0] + ta
    power = v * v / (r0 * (1 + a * t1 + b * t1 * t1))
    flow = g12 * (x[0] - x[1])
    return ca.vertcat((power - flow - f * g1a * x[0]) / c1, (flow - f * g2a * x[1]) / c2)


@lru_cache(maxsize=16)
def network_step(dt_s: float, substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """One sample ``(x, [v, fan], p) -> x_next``: a CasADi ``rk`` integrator (fixed-step RK4).

    The voltage and fan state are held over the sample (the DAC's zero-order hold).
    """
    x = ca.MX.sym("x", 2)
    u = ca.MX.sym("u", 2)
    p = ca.MX.sym("p", len(NETWORK_PARAM_NAMES))
    dae = {"x": x, "u": u, "p": p, "ode": network_rhs(x, u[0], u[1], p)}
    # simplify: the integrator as one expression (not a call node), so expand() gives plain SX
    opts = {"number_of_finite_elements": int(substeps), "simplify": True}
    F = ca.integrator("network_rk4", "rk", dae, 0.0, dt_s, opts)
    xf = F(x0=x, u=u, p=p)["xf"]
    # expanded to SX: one flat expression graph per sample, cheap to repeat and to differentiate
    return ca.Function("network_step", [x, u, p], [xf], ["x", "u", "p"], ["x_next"]).expand()


@lru_cache(maxsize=32)
def network_simulation(dt_s: float, n_samples: int, substeps: int = DEFAULT_SUBSTEPS) -> ca.Function:
    """``(x0, U [2 x N], p) -> (X [2 x N])``: the step under ``mapaccum`` (states ``x_1 .. x_N``)."""
    return network_step(dt_s, substeps).mapaccum("network_sim", n_samples, [0], [0])


@dataclass(frozen=True)
class NetworkModel:
    """A two-node thermal network with known (or identified) parameters.

    Parameters
    ----------
    params
        Every entry of :data:`NETWORK_PARAM_NAMES` (SI units, temperatures in C).
    dt_s
        Sample time of simulation and of the linearisation.
    name, source
        Labels.
    substeps
        RK4 steps per sample.
    """

    params: Mapping[str, float]
    dt_s: float = 0.055
    name: str = "network"
    source: str = ""
    substeps: int = DEFAULT_SUBSTEPS
    _p: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        missing = [k for k in NETWORK_PARAM_NAMES if k not in self.params]
        extra = [k for k in self.params if k not in NETWORK_PARAM_NAMES]
        if missing or extra:
            raise ConfigError(
                f"network params: missing {missing or 'none'}, unexpected {extra or 'none'}; expected "
                f"{', '.join(NETWORK_PARAM_NAMES)}"
            )
        values = {k: float(self.params[k]) for k in NETWORK_PARAM_NAMES}
        for k in POSITIVE:
            if not (math.isfinite(values[k]) and values[k] > 0):
                raise ConfigError(f"network params.{k} = {values[k]!r}: expected a finite number > 0")
        object.__setattr__(self, "params", MappingProxyType(values))
        p = np.array([values[k] for k in NETWORK_PARAM_NAMES])
        p.setflags(write=False)
        object.__setattr__(self, "_p", p)

    @property
    def p(self) -> np.ndarray:
        """Parameter vector in :data:`NETWORK_PARAM_NAMES` order."""
        return self._p

    @property
    def ambient_c(self) -> float:
        """Ambient temperature."""
        return float(self.params["ambient_c"])

    @property
    def film(self) -> Film:
        """The film's resistance law."""
        return Film(self.params["R0_ohm"], self.params["A"], self.params["B"])

    def simulate(
        self, voltage_v: np.ndarray, fan: np.ndarray | float = 1.0, x0: np.ndarray | None = None
    ) -> np.ndarray:
        """Film temperature ``T1`` at ``t_0 .. t_{N-1}`` for voltages held over each sample.

        Parameters
        ----------
        voltage_v
            ``v_0 .. v_{N-1}``.
        fan
            Fan state per sample (or one value).
        x0
            Initial rises ``(T1 - Ta, T2 - Ta)`` (default: at ambient).
        """
        v = np.asarray(voltage_v, dtype=float).ravel()
        f = np.broadcast_to(np.asarray(fan, dtype=float), v.shape)
        x_init = np.zeros(2) if x0 is None else np.asarray(x0, dtype=float)
        X = np.array(network_simulation(self.dt_s, v.size, self.substeps)(x_init, np.vstack([v, f]), self._p))
        rises = np.concatenate([x_init[:1], X[0, :-1]])
        return rises + self.ambient_c

    def linear_matrices(self, fan_on: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` of ``d(dT)/dt = A dT + b P`` (``P`` in W)."""
        q = self.params
        f = q["fan_factor"] if fan_on else 1.0
        c1, c2, g12 = q["C1_j_per_k"], q["C2_j_per_k"], q["G12_w_per_k"]
        g1, g2 = g12 + f * q["G1a_w_per_k"], g12 + f * q["G2a_w_per_k"]
        return np.array([[-g1 / c1, g12 / c1], [g12 / c2, -g2 / c2]]), np.array([1.0 / c1, 0.0])

    def power_model(self, fan_on: bool = True, name: str | None = None) -> HammersteinModel:
        """The exact linearisation: ``T1(s) / P(s)`` as a Hammerstein model with ``input: power`` (mW).

        With the fan state fixed the network is linear in ``P``; the film law
        goes with it so a controller can turn a power into ``v = sqrt(P R / 1000)``.
        """
        q = self.params
        f = q["fan_factor"] if fan_on else 1.0
        c1, c2, g12 = q["C1_j_per_k"], q["C2_j_per_k"], q["G12_w_per_k"]
        g1, g2 = g12 + f * q["G1a_w_per_k"], g12 + f * q["G2a_w_per_k"]
        params = {
            "a1": g1 / c1 + g2 / c2,
            "a2": (g1 * g2 - g12 * g12) / (c1 * c2),
            "b1": 1.0 / c1 / MW_PER_W,
            "b2": g2 / (c1 * c2) / MW_PER_W,
        }
        return HammersteinModel(
            Structure(n=2, m=1, input="power"),
            params,
            ambient_c=self.ambient_c,
            dt_s=self.dt_s,
            name=name or f"{self.name}_power",
            source=f"exact linearisation in P of network model {self.name} (fan {'on' if fan_on else 'off'})",
            film=self.film,
        )

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping ``{name, source, structure: network, params, dt_s}``."""
        return {
            "name": self.name,
            "source": self.source,
            "structure": "network",
            "params": dict(self.params),
            "dt_s": float(self.dt_s),
        }

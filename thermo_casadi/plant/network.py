"""A two-node lumped thermal model of the chip, heated through its Pt film.

::

    C1 dT1/dt = P - G12 (T1 - T2) - G1a (T1 - Ta)      node 1: membrane with the Pt film
    C2 dT2/dt = G12 (T1 - T2) - G2a (T2 - Ta)          node 2: chamber, liquid and frame
    P = v^2 / R(T1),  R(T) = R0 (1 + A T + B T^2)      the film heats and senses node 1

The fan multiplies ``G1a`` and ``G2a`` by ``fan_factor``. Because ``R`` rises
with ``T1``, the heater power per V^2 falls as the chip heats: the gain per V^2
of this plant falls with temperature, the static nonlinearity the Hammerstein
polynomial ``q(u)`` stands for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .platinum import IEC_A, IEC_B, cvd_resistance

#: Longest RK4 sub-step; the fast pole is ~ -2.5 1/s, so h * |lambda| <= 0.0125.
MAX_SUBSTEP_S = 0.005


@dataclass(frozen=True)
class NetworkParams:
    """Parameters of the two-node network (SI units, temperatures in C).

    Parameters
    ----------
    C1_j_per_k, C2_j_per_k
        Heat capacities of node 1 (film) and node 2.
    G12_w_per_k, G1a_w_per_k, G2a_w_per_k
        Conductances node 1 - node 2, node 1 - ambient, node 2 - ambient (fan off).
    R0_ohm, A, B
        Callendar-Van Dusen coefficients of the film (heater and sensor).
    ambient_c
        Ambient temperature.
    fan_factor
        Multiplies ``G1a`` and ``G2a`` while the fan is on (>= 1 for a fan that cools).
    """

    C1_j_per_k: float
    C2_j_per_k: float
    G12_w_per_k: float
    G1a_w_per_k: float
    G2a_w_per_k: float
    R0_ohm: float = 100.0
    A: float = IEC_A
    B: float = IEC_B
    ambient_c: float = 25.0
    fan_factor: float = 1.0

    def resistance(self, t1_c: Any) -> Any:
        """Film resistance at ``t1_c`` in ohm."""
        return cvd_resistance(t1_c, self.R0_ohm, self.A, self.B)

    def conductances(self, fan_on: Any) -> tuple[Any, Any, Any]:
        """``(G12, G1a, G2a)`` with the fan state applied (``fan_on`` may be a boolean array)."""
        f = (
            np.where(fan_on, self.fan_factor, 1.0)
            if np.ndim(fan_on)
            else (self.fan_factor if fan_on else 1.0)
        )
        return self.G12_w_per_k, self.G1a_w_per_k * f, self.G2a_w_per_k * f

    def linear_matrices(self, fan_on: bool) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` of ``d(dT)/dt = A dT + b P`` with ``dT = T - Ta`` (temperature rises)."""
        g12, g1a, g2a = self.conductances(fan_on)
        A = np.array(
            [
                [-(g12 + g1a) / self.C1_j_per_k, g12 / self.C1_j_per_k],
                [g12 / self.C2_j_per_k, -(g12 + g2a) / self.C2_j_per_k],
            ]
        )
        return A, np.array([1.0 / self.C1_j_per_k, 0.0])

    def transfer_function(self, fan_on: bool) -> tuple[np.ndarray, np.ndarray]:
        """``T1(s)/P(s) = (num, den)``, highest power first, ``den[0] = 1`` (K/W)."""
        g12, g1a, g2a = self.conductances(fan_on)
        c1, c2 = self.C1_j_per_k, self.C2_j_per_k
        g1, g2 = g12 + g1a, g12 + g2a
        num = np.array([1.0 / c1, g2 / (c1 * c2)])
        den = np.array([1.0, g1 / c1 + g2 / c2, (g1 * g2 - g12 * g12) / (c1 * c2)])
        return num, den

    def steady_rise(self, power_w: float, fan_on: bool) -> tuple[float, float]:
        """Steady ``(T1 - Ta, T2 - Ta)`` for a constant heater power."""
        A, b = self.linear_matrices(fan_on)
        d = np.linalg.solve(-A, b * power_w)
        return float(d[0]), float(d[1])

    def steady_temperature(self, voltage_v: float, fan_on: bool) -> float:
        """Steady ``T1`` for a constant heater voltage (solves ``P = v^2 / R(T1)``)."""
        k1 = self.steady_rise(1.0, fan_on)[0]  # K per W at node 1
        t1 = self.ambient_c
        for _ in range(100):  # contraction: d/dT1 of the right side is small (k1 v^2 R'/R^2 << 1)
            t_new = self.ambient_c + k1 * voltage_v**2 / self.resistance(t1)
            if abs(t_new - t1) < 1e-12:
                break
            t1 = t_new
        return t1


class ThermalNetworkPlant:
    """Integrate :class:`NetworkParams` by RK4 with sub-steps of at most 5 ms."""

    def __init__(self, params: NetworkParams) -> None:
        self.params = params
        self.ambient_c = params.ambient_c
        self.t1 = self.t2 = params.ambient_c

    @property
    def temperature_c(self) -> float:
        """Temperature of node 1 (the film)."""
        return self.t1

    def reset(self) -> None:
        """Both nodes at ambient."""
        self.t1 = self.t2 = self.params.ambient_c

    def step(self, voltage_v: float, dt_s: float, fan_on: bool, steps: int = 1) -> None:
        """Advance ``steps`` times ``dt_s`` with ``voltage_v`` on the heater."""
        self.t1, self.t2 = network_rk4(self.params, self.t1, self.t2, voltage_v, dt_s, fan_on, steps)

    def describe(self) -> dict[str, object]:
        """Kind and parameters."""
        from dataclasses import asdict

        return {"kind": "thermal_network", "params": asdict(self.params)}


def network_rk4(
    p: NetworkParams, t1: Any, t2: Any, voltage_v: Any, dt_s: float, fan_on: Any, steps: int = 1
) -> tuple[Any, Any]:
    """RK4 of the two-node network over ``steps * dt_s`` with sub-steps of at most 5 ms.

    Plain arithmetic, so the fields of ``p``, the temperatures, the voltage
    and the fan state may be numbers (one chip) or arrays (a batch of chips,
    :mod:`thermo_casadi.robustness.batch`): both give the same numbers.

    Returns
    -------
    tuple
        The new ``(t1, t2)``.
    """
    g12, g1a, g2a = p.conductances(fan_on)
    c1, c2, ta, v2 = p.C1_j_per_k, p.C2_j_per_k, p.ambient_c, voltage_v * voltage_v
    res = p.resistance

    def rhs(t1: Any, t2: Any) -> tuple[Any, Any]:
        flow = g12 * (t1 - t2)
        return (v2 / res(t1) - flow - g1a * (t1 - ta)) / c1, (flow - g2a * (t2 - ta)) / c2

    n = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9)) * steps
    h = dt_s * steps / n
    for _ in range(n):
        k1 = rhs(t1, t2)
        k2 = rhs(t1 + 0.5 * h * k1[0], t2 + 0.5 * h * k1[1])
        k3 = rhs(t1 + 0.5 * h * k2[0], t2 + 0.5 * h * k2[1])
        k4 = rhs(t1 + h * k3[0], t2 + h * k3[1])
        t1 = t1 + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        t2 = t2 + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return t1, t2

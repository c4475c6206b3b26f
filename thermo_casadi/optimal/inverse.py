"""The static nonlinearity and its inverse: heater voltage <-> q.

Optimal control and MPC work in ``q`` (the dynamics are linear in it); the
heater needs ``v``. ``q(u)`` is increasing on the operating range, so the
inverse is unique there: closed form for ``m <= 2``, safeguarded Newton
(bisection fallback) for higher orders.
"""

from __future__ import annotations

import math

import numpy as np

from ..deprecation import renamed_kwargs
from ..model import HammersteinModel


@renamed_kwargs({"v_max": "v_max_v"})
def u_max_of(model: HammersteinModel, v_max_v: float, temperature_c: float | None = None) -> float:
    """Model input at full heater voltage; for ``input: power`` at the film temperature given.

    Without a temperature, a power model gets its largest value (at 0 C, where
    the film's resistance is ``R0``).
    """
    if model.structure.input == "power":
        film = model.require_film()
        return float(film.power_mw(v_max_v, 0.0 if temperature_c is None else temperature_c))
    return float(model.structure.u_of_v(v_max_v))


@renamed_kwargs({"v_max": "v_max_v"})
def q_max(model: HammersteinModel, v_max_v: float, temperature_c: float | None = None) -> float:
    """``q`` at full heater voltage ``v_max_v`` (power models: at ``temperature_c``, see :func:`u_max_of`)."""
    return float(
        model.q_of_v(u_max_of(model, v_max_v, temperature_c))
        if model.structure.input == "power"
        else model.q_of_v(v_max_v)
    )


def u_of_q(model: HammersteinModel, q: float, u_max: float) -> float:
    """The input ``u`` in ``[0, u_max]`` with ``q(u) = q`` (clipped to the range)."""
    p = [float(model.params[k]) for k in model.structure.p_names]
    q = float(q)
    if q <= 0.0:
        return 0.0
    if not p:
        return min(q, u_max)
    if len(p) == 1 and p[0] != 0.0:
        # q = u + p1 u^2: the root that tends to q as p1 -> 0 (stable form, no cancellation)
        disc = 1.0 + 4.0 * p[0] * q
        u = 2.0 * q / (1.0 + math.sqrt(disc)) if disc > 0 else u_max
        return min(max(u, 0.0), u_max)

    def poly(u: float) -> tuple[float, float]:
        acc = 0.0
        for c in reversed(p):
            acc = (acc + c) * u
        # q = u (1 + acc(u)); acc(u) = sum c_i u^i
        return u * (1.0 + acc), 1.0 + acc + u * _dacc(p, u)

    lo, hi = 0.0, u_max
    if poly(hi)[0] <= q:
        return u_max
    u = min(q, u_max)
    for _ in range(60):
        f, df = poly(u)
        f -= q
        if abs(f) <= 1e-14 * max(1.0, q):
            return u
        if f > 0:
            hi = u
        else:
            lo = u
        step = u - f / df if df > 0 else 0.5 * (lo + hi)
        u = step if lo < step < hi else 0.5 * (lo + hi)
    return u


def _dacc(p: list[float], u: float) -> float:
    """Derivative of ``sum_i p_i u^i`` (i from 1)."""
    return sum(i * c * u ** (i - 1) for i, c in enumerate(p, start=1))


@renamed_kwargs({"v_max": "v_max_v"})
def v_of_q(model: HammersteinModel, q: float, v_max_v: float, temperature_c: float | None = None) -> float:
    """Heater voltage in ``[0, v_max_v]`` that produces ``q`` (saturating outside the range).

    Parameters
    ----------
    model
        The model (its polynomial; for ``input: power`` its film).
    q
        Demanded ``q``.
    v_max_v
        Heater limit in V.
    temperature_c
        Film temperature over the sample, for a power model (``v = sqrt(P R(T) / 1000)``);
        without one it uses 0 C.
    """
    u_max = u_max_of(model, v_max_v, temperature_c)
    u = u_of_q(model, q, u_max)
    if model.structure.input == "power":
        t = 0.0 if temperature_c is None else temperature_c
        v = float(model.require_film().voltage_for(u, t))
    else:
        v = math.sqrt(u) if model.structure.input == "v2" else u
    return min(max(v, 0.0), v_max_v)


@renamed_kwargs({"v_max": "v_max_v"})
def v_of_q_array(model: HammersteinModel, q: np.ndarray, v_max_v: float) -> np.ndarray:
    """:func:`v_of_q` element-wise."""
    return np.array([v_of_q(model, float(x), v_max_v) for x in np.ravel(q)])

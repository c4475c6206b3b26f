"""Platinum resistance thermometry: IEC 60751 Callendar-Van Dusen equation and its inverse."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: IEC 60751 coefficients (alpha = 0.00385).
IEC_A = 3.9083e-3
IEC_B = -5.775e-7
IEC_C = -4.183e-12


def cvd_resistance(t_c: Any, r0_ohm: Any = 100.0, a: Any = IEC_A, b: Any = IEC_B) -> Any:
    """Callendar-Van Dusen resistance ``R(T)`` in ohm (IEC 60751; the C term below 0 C).

    Works element-wise on numpy arrays too (the batch simulation steps many
    chips at once with the same arithmetic, so both give the same numbers).

    Parameters
    ----------
    t_c
        Temperature in C (a number or an array).
    r0_ohm
        Resistance at 0 C.
    a, b
        Coefficients (IEC 60751 defaults).

    Returns
    -------
    float or numpy.ndarray
        Resistance in ohm.
    """
    r = 1.0 + a * t_c + b * t_c * t_c
    if isinstance(t_c, float) or np.ndim(t_c) == 0:  # a float first: np.ndim costs more than the rest
        if t_c < 0.0:
            r += IEC_C * (t_c - 100.0) * t_c**3
    else:
        low = t_c < 0.0
        if np.any(low):
            r = r + np.where(low, IEC_C * (t_c - 100.0) * t_c**3, 0.0)
    return r0_ohm * r


def cvd_temperature(r_ohm: Any, r0_ohm: Any = 100.0, a: Any = IEC_A, b: Any = IEC_B) -> Any:
    """Inverse of :func:`cvd_resistance`: temperature in C for a resistance in ohm.

    Closed form at or above 0 C; below 0 C a few Newton steps on the full
    equation (converges to 1e-9 C from the quadratic's answer). Arrays are
    converted element-wise with the same arithmetic (NaN where no
    temperature gives that resistance).

    Parameters
    ----------
    r_ohm
        Resistance in ohm (a number or an array).
    r0_ohm
        Resistance at 0 C.
    a, b
        Coefficients (IEC 60751 defaults).

    Returns
    -------
    float or numpy.ndarray
        Temperature in C.
    """
    if np.ndim(r_ohm) or np.ndim(r0_ohm) or np.ndim(a) or np.ndim(b):
        return _cvd_temperature_array(r_ohm, r0_ohm, a, b)
    ratio = r_ohm / r0_ohm
    if b == 0.0:
        t = (ratio - 1.0) / a
    else:
        disc = a * a - 4.0 * b * (1.0 - ratio)
        if disc < 0.0:
            return math.nan
        t = (-a + math.sqrt(disc)) / (2.0 * b)
    if t < 0.0:
        for _ in range(20):
            f = cvd_resistance(t, r0_ohm, a, b) - r_ohm
            df = r0_ohm * (a + 2 * b * t + IEC_C * (4 * t**3 - 300.0 * t * t))
            step = f / df
            t -= step
            if abs(step) < 1e-12:
                break
    return t


def _cvd_temperature_array(r_ohm: Any, r0_ohm: Any, a: Any, b: Any) -> np.ndarray:
    """:func:`cvd_temperature` on arrays: the closed form vectorised, the rare Newton case per element."""
    r, r0, a, b = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (r_ohm, r0_ohm, a, b)))
    ratio = r / r0
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = a * a - 4.0 * b * (1.0 - ratio)
        quad = (-a + np.sqrt(np.where(disc < 0.0, np.nan, disc))) / (2.0 * b)
        t = np.where(b == 0.0, (ratio - 1.0) / a, quad)
    for i in np.flatnonzero(t < 0.0):  # below 0 C: the scalar Newton steps
        t.flat[i] = cvd_temperature(float(r.flat[i]), float(r0.flat[i]), float(a.flat[i]), float(b.flat[i]))
    return t

"""Platinum resistance thermometry: IEC 60751 Callendar-Van Dusen equation and its inverse."""

from __future__ import annotations

import math

#: IEC 60751 coefficients (alpha = 0.00385).
IEC_A = 3.9083e-3
IEC_B = -5.775e-7
IEC_C = -4.183e-12


def cvd_resistance(t_c: float, r0_ohm: float = 100.0, a: float = IEC_A, b: float = IEC_B) -> float:
    """Callendar-Van Dusen resistance ``R(T)`` in ohm (IEC 60751; the C term below 0 C).

    Parameters
    ----------
    t_c
        Temperature in C.
    r0_ohm
        Resistance at 0 C.
    a, b
        Coefficients (IEC 60751 defaults).

    Returns
    -------
    float
        Resistance in ohm.
    """
    r = 1.0 + a * t_c + b * t_c * t_c
    if t_c < 0.0:
        r += IEC_C * (t_c - 100.0) * t_c**3
    return r0_ohm * r


def cvd_temperature(r_ohm: float, r0_ohm: float = 100.0, a: float = IEC_A, b: float = IEC_B) -> float:
    """Inverse of :func:`cvd_resistance`: temperature in C for a resistance in ohm.

    Closed form at or above 0 C; below 0 C a few Newton steps on the full
    equation (converges to 1e-9 C from the quadratic's answer).

    Parameters
    ----------
    r_ohm
        Resistance in ohm.
    r0_ohm
        Resistance at 0 C.
    a, b
        Coefficients (IEC 60751 defaults).

    Returns
    -------
    float
        Temperature in C.
    """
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

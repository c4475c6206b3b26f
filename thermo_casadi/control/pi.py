"""The discrete PI core shared by every controller and by the tuner.

One function computes the PI output and the integral update, so the loop that
was tuned (:mod:`.tuning`) is the loop that runs (:mod:`.law`, the generated C).
The integral is kept in the units of the PI output (``z = kc / ti * sum e dt``),
so changing ``kc`` or ``ti`` on line does not make the output jump.

Two discretisations of ``q = kc (e + 1/ti * integral e dt)``, both explicit:

``before`` (integral updated before it is used, the default; reproduces the paper)
    ``z_k = z_{k-1} + kc/ti * dt * e_k``,  ``q_k = kc e_k + z_k``
``after`` (integral updated after the output)
    ``q_k = kc e_k + z_{k-1}``,  ``z_k = z_{k-1} + kc/ti * dt * e_k``
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import casadi as ca

Discretisation = Literal["before", "after"]
DISCRETISATIONS: tuple[str, ...] = ("before", "after")


def check_discretisation(value: str, where: str = "discretisation") -> Discretisation:
    """Return ``value`` if it is a known discretisation, else raise ``ValueError`` naming it."""
    if value not in DISCRETISATIONS:
        raise ValueError(f"{where} = {value!r}: expected one of {', '.join(DISCRETISATIONS)}")
    return value  # type: ignore[return-value]


@lru_cache(maxsize=8)
def pi_function(dt_s: float, discretisation: Discretisation = "before") -> ca.Function:
    """``(e, z, kc, ti) -> (out, z_next)``: one unsaturated PI sample.

    Parameters
    ----------
    dt_s
        Sample time in seconds.
    discretisation
        ``"before"`` or ``"after"`` (see the module docstring).

    Returns
    -------
    casadi.Function
        SX function; ``out`` is the PI output for this sample, ``z_next`` the
        integral to pass to the next sample (no anti-windup here: the law adds it).
    """
    check_discretisation(discretisation)
    e, z, kc, ti = (ca.SX.sym(name) for name in ("e", "z", "kc", "ti"))
    z_next = z + kc / ti * dt_s * e
    out = kc * e + (z_next if discretisation == "before" else z)
    return ca.Function("pi", [e, z, kc, ti], [out, z_next], ["e", "z", "kc", "ti"], ["out", "z_next"])


def pi_transfer_coefficients(kc: float, ti: float, dt_s: float, discretisation: Discretisation):
    """``(num, den)`` of ``C(z)`` in powers of ``z`` (highest first) for the loop analysis.

    ``before``: ``C(z) = kc + kc dt / ti * z / (z - 1)``;
    ``after``: ``C(z) = kc + kc dt / ti / (z - 1)``.

    Parameters
    ----------
    kc, ti
        PI gains.
    dt_s
        Sample time in s.
    discretisation
        ``"before"`` or ``"after"``.

    Returns
    -------
    tuple
        ``(num, den)`` coefficient lists.
    """
    ki_dt = kc / ti * dt_s
    if check_discretisation(discretisation) == "before":
        return [kc + ki_dt, -kc], [1.0, -1.0]
    return [kc, ki_dt - kc], [1.0, -1.0]

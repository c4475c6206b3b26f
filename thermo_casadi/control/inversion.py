"""Inverting the model's input polynomial ``q = u + p1 u^2 + ... + p_{m-1} u^m``.

The linearizing controller computes a demand ``q`` and needs the heater input
``u`` that produces it. Every expression here is built from CasADi operations
without loops that depend on data (``if_else`` instead of branches, a fixed
number of iterations), so it generates straight-line C code:

* ``m = 1``: ``u = q``;
* ``m = 2``: the stable root ``u = 2 q / (1 + sqrt(1 + 4 p1 q))`` (no
  cancellation when ``p1`` is small, exact for ``p1 = 0``);
* ``m >= 3``: safeguarded Newton on the bracket ``[0, u_max]``: start from the
  ``m = 2`` root, take Newton steps, and fall back to bisection whenever a step
  would leave the current bracket. A fixed number of iterations (default 40)
  is far more than the ~5 that the paper's model 5 needs, and bisection
  guarantees progress on any polynomial that increases on ``[0, u_max]``.

The inversion is valid where ``q`` increases with ``u`` (``dq/du > 0`` on
``[0, u_max]``); :func:`increasing_range` finds that range numerically.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

#: Newton/bisection iterations for m >= 3 (straight-line code; cheap).
DEFAULT_ITERATIONS = 40


def poly_q(u, p: Sequence):
    """``q(u) = u (1 + p1 u + ... + p_{m-1} u^{m-1})`` in Horner form (SX, MX or numbers)."""
    acc = 0
    for coeff in reversed(list(p)):
        acc = (acc + coeff) * u
    return u * (1 + acc)


def poly_dq(u, p: Sequence):
    """``dq/du = 1 + 2 p1 u + ... + m p_{m-1} u^{m-1}``."""
    acc = 0
    p = list(p)
    for i in range(len(p), 0, -1):
        acc = (acc + (i + 1) * p[i - 1]) * u
    return 1 + acc


def invert_q(q, p: Sequence, u_max, iterations: int = DEFAULT_ITERATIONS):
    """The ``u`` in ``[0, u_max]`` with ``q(u) = q``, for ``q`` in ``[0, q(u_max)]``.

    Parameters
    ----------
    q
        Demand (CasADi SX/MX expression); callers clip it to ``[0, q(u_max)]``.
    p
        Polynomial coefficients ``p1 .. p_{m-1}`` (expressions or numbers).
    u_max
        Upper end of the valid range.
    iterations
        Safeguarded Newton iterations for ``m >= 3``.

    Returns
    -------
    casadi expression
        ``u``; exact to rounding for ``m <= 2``, to ~1 ulp after convergence for ``m >= 3``.
    """
    p = list(p)
    if not p:
        return q
    # the m = 2 root; fmax guards the square root when p1 < 0 and q is out of range
    u = 2 * q / (1 + ca.sqrt(ca.fmax(1 + 4 * p[0] * q, 0)))
    if len(p) == 1:
        return u
    lo = ca.SX.zeros(1) if isinstance(q, ca.SX) else 0 * q
    hi = u_max + 0 * q
    u = ca.fmin(ca.fmax(u, 0), u_max)
    for _ in range(iterations):
        f = poly_q(u, p) - q
        lo = ca.if_else(f <= 0, u, lo)
        hi = ca.if_else(f >= 0, u, hi)
        step = u - f / ca.fmax(poly_dq(u, p), 1e-300)
        u = ca.if_else(ca.logic_and(step >= lo, step <= hi), step, 0.5 * (lo + hi))
    return u


def increasing_range(p: Sequence[float]) -> float:
    """Largest ``u_top`` such that ``dq/du > 0`` on ``[0, u_top)`` (``inf`` if always increasing).

    Parameters
    ----------
    p
        Numeric coefficients ``p1 .. p_{m-1}``.
    """
    p = [float(c) for c in p]
    if not any(p):
        return float("inf")
    # dq/du coefficients, highest power first: m p_{m-1}, ..., 2 p1, 1
    coeffs = [(i + 1) * p[i - 1] for i in range(len(p), 0, -1)] + [1.0]
    roots = np.roots(np.trim_zeros(coeffs, "f"))
    real_pos = [r.real for r in roots if abs(r.imag) <= 1e-12 * max(1.0, abs(r)) and r.real > 0]
    return min(real_pos) if real_pos else float("inf")

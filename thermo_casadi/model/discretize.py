"""Exact zero-order-hold discretisation that stays differentiable in CasADi.

``casadi.expm`` needs the slicot plugin, which the PyPI wheel does not ship.
We use the matrix exponential of the augmented matrix
``M = [[A, B], [0, 0]] * dt``, ``expm(M) = [[Ad, Bd], [0, I]]``, computed by
a Taylor series with scaling and squaring. With ``||M / 2^s||_1 <= 1/2`` and
order 14 the truncation error is below 1e-16 relative; every operation is
an ordinary CasADi expression, so Jacobians with respect to the model
parameters are exact.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

TAYLOR_ORDER = 14
#: Target 1-norm of the scaled matrix; squarings are chosen to get below it.
SCALED_NORM = 0.5


def squarings_for(norm_1: float, margin: int = 0) -> int:
    """Number of squarings needed for a matrix of 1-norm ``norm_1``.

    Parameters
    ----------
    norm_1
        1-norm of ``[[A, B], [0, 0]] * dt`` (numeric).
    margin
        Extra squarings, for when the parameters will move (identification);
        each one costs about one bit of accuracy at most.
    """
    if not math.isfinite(norm_1):
        raise ValueError(f"matrix norm {norm_1!r} is not finite")
    if norm_1 <= SCALED_NORM:
        return margin
    return math.ceil(math.log2(norm_1 / SCALED_NORM)) + margin


def augmented_norm(A: np.ndarray, B: np.ndarray, dt: float) -> float:
    """1-norm of the augmented matrix ``[[A, B], [0, 0]] * dt`` (numbers)."""
    M = np.zeros((A.shape[0] + 1, A.shape[0] + 1))
    M[:-1, :-1] = A
    M[:-1, -1:] = np.reshape(B, (-1, 1))
    return float(np.abs(M * dt).sum(axis=0).max())


def expm_taylor(M: ca.SX | ca.MX | ca.DM, squarings: int, order: int = TAYLOR_ORDER):
    """Matrix exponential by Taylor series with ``squarings`` squarings.

    Parameters
    ----------
    M
        Square CasADi matrix (symbolic or numeric).
    squarings
        ``s`` such that ``||M|| / 2^s`` is small (see :func:`squarings_for`).
    order
        Degree of the Taylor polynomial.
    """
    n = M.shape[0]
    X = M / (2.0**squarings)
    E = ca.DM.eye(n)
    # Horner: I + X (I + X/2 (I + X/3 (...)))
    for k in range(order, 0, -1):
        E = ca.DM.eye(n) + ca.mtimes(X, E) / k
    for _ in range(squarings):
        E = ca.mtimes(E, E)
    return E


def zoh(A, B, dt: float, squarings: int):
    """Exact zero-order-hold ``(Ad, Bd)`` of ``dx/dt = A x + B q``.

    Parameters
    ----------
    A, B
        Continuous-time matrices (CasADi SX/MX/DM), ``n x n`` and ``n x 1``.
    dt
        Sample time in seconds (the DAC holds ``q`` over one sample).
    squarings
        Number of squarings, e.g. from :func:`squarings_for`.
    """
    n = A.shape[0]
    M = ca.vertcat(ca.horzcat(A, B), ca.DM.zeros(1, n + 1)) * dt
    E = expm_taylor(M, squarings)
    return E[:n, :n], E[:n, n]

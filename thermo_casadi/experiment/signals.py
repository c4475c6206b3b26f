"""Test signals on the sample grid ``t_k = k * dt``: step, PRBS, multi-level, set-point schedules."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Feedback taps of maximal-length LFSRs (x^n + x^m + 1), period 2^n - 1.
LFSR_TAPS = {5: 3, 6: 5, 7: 6, 9: 5, 10: 7, 11: 9}


def step(n: int, dt_s: float, v0: float, v1: float, at_s: float) -> np.ndarray:
    """A voltage step: ``v0`` before ``at_s``, ``v1`` from the first sample at or after it.

    Parameters
    ----------
    n
        Number of samples.
    dt_s
        Sample time in s.
    v0, v1
        Voltages before and after, in V.
    at_s
        Time of the step in s.

    Returns
    -------
    numpy.ndarray
        ``n`` voltages.
    """
    t = np.arange(n) * dt_s
    return np.where(t < at_s - 1e-12, v0, v1).astype(float)


def prbs_bits(n_bits: int, order: int = 9, seed: int = 1) -> np.ndarray:
    """``n_bits`` of a maximal-length pseudo-random binary sequence (0/1).

    A Fibonacci LFSR of ``order`` (5, 6, 7, 9, 10 or 11) started from state
    ``seed`` (1 .. 2^order - 1); the sequence repeats after ``2^order - 1`` bits.
    """
    if order not in LFSR_TAPS:
        raise ValueError(f"PRBS order {order}: expected one of {', '.join(map(str, LFSR_TAPS))}")
    period = (1 << order) - 1
    state = seed % period or 1
    tap = LFSR_TAPS[order]
    out = np.empty(n_bits, dtype=int)
    for i in range(n_bits):
        bit = ((state >> (order - 1)) ^ (state >> (tap - 1))) & 1
        out[i] = state & 1
        state = ((state << 1) | bit) & period
    return out


def prbs(
    n: int, dt_s: float, low: float, high: float, bit_s: float, order: int = 9, seed: int = 1
) -> np.ndarray:
    """PRBS between ``low`` and ``high``, each bit held for ``bit_s`` (rounded to whole samples).

    Parameters
    ----------
    n
        Number of samples.
    dt_s
        Sample time in s.
    low, high
        The two levels.
    bit_s
        Duration of one bit in s.
    order, seed
        Shift-register order and start state.

    Returns
    -------
    numpy.ndarray
    """
    per_bit = max(1, round(bit_s / dt_s))
    bits = prbs_bits(-(-n // per_bit), order, seed)
    return np.where(np.repeat(bits, per_bit)[:n] == 1, high, low).astype(float)


def multilevel(n: int, dt_s: float, levels: Sequence[float], hold_s: float, seed: int = 1) -> np.ndarray:
    """Levels drawn at random (never the same twice in a row), each held ``hold_s``.

    Parameters
    ----------
    n
        Number of samples.
    dt_s
        Sample time in s.
    levels
        The levels to draw from.
    hold_s
        How long each level is held, in s.
    seed
        Random seed.

    Returns
    -------
    numpy.ndarray
    """
    if len(levels) < 2:
        raise ValueError(f"multilevel: {len(levels)} level(s), expected at least 2")
    rng = np.random.default_rng(seed)
    per = max(1, round(hold_s / dt_s))
    out = np.empty(n)
    last = -1
    for start in range(0, n, per):
        choice = int(rng.integers(len(levels) - 1)) if last >= 0 else int(rng.integers(len(levels)))
        if last >= 0 and choice >= last:
            choice += 1  # skip the level we are on
        out[start : start + per] = levels[choice]
        last = choice
    return out


def schedule(n: int, dt_s: float, points: Sequence[tuple[float, float]]) -> np.ndarray:
    """Piecewise-constant values: ``points = [(t0, x0), (t1, x1), ...]`` (``t0`` must be 0)."""
    t = np.arange(n) * dt_s
    times = np.array([p[0] for p in points], dtype=float)
    values = np.array([p[1] for p in points], dtype=float)
    idx = np.searchsorted(times, t + 1e-12, side="right") - 1
    return values[np.clip(idx, 0, len(values) - 1)]

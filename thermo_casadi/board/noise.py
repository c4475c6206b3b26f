"""The simulated boards' sensor noise: one generator, shared by the single board and the batch.

The noise is ``random.Random(seed).gauss``'s sequence: Python's ``random``
and numpy's legacy ``RandomState`` are the same Mersenne Twister giving the
same 53-bit doubles, so a chip's generator starts from
``random.Random(seed).getstate()``, and ``gauss``'s Box-Muller pairs
(cosine first, then the cached sine) are computed a block at a time.

The uniform draws are exact, but the transform's ``cos``, ``sin`` and
``log`` are numpy's, whose SIMD paths differ by CPU (on AVX-512 machines
they are up to 1 ulp from the C library's that ``random.gauss`` uses). So
every simulated board draws from :func:`gauss_block` -- the Python board,
the host-compiled firmware's analogue model and the batch alike, each chip
its own block of :data:`BLOCK` samples with the same numpy calls -- and the
batch equals the board bit for bit on whatever CPU both run on. Against
``random.gauss`` itself the stream agrees to a few ulp (:data:`GAUSS_ATOL`).
"""

from __future__ import annotations

import math
import random

import numpy as np

#: Samples drawn per refill (even: Box-Muller gives pairs).
BLOCK = 256
#: ``random.TWOPI``.
TWO_PI = 2.0 * math.pi
#: How close a standard normal of the stream is to ``random.Random(seed).gauss(0, 1)``'s (absolute):
#: libm against numpy's SIMD ``cos``/``sin``/``log``, a few ulp of values up to ~6.
GAUSS_ATOL = 1e-14


def mersenne_twister(seed: int) -> np.random.RandomState:
    """A numpy generator in the state of ``random.Random(seed)`` (the same uniform doubles)."""
    state = random.Random(int(seed)).getstate()[1]
    rs = np.random.RandomState()
    rs.set_state(("MT19937", np.array(state[:624], dtype=np.uint32), state[624], 0, 0.0))
    return rs


def seed_words(seed: int) -> list[int]:
    """The key ``random.seed(seed)`` gives ``init_by_array``: the 32-bit words of ``|seed|``, low first.

    CPython seeds from the absolute value of an int (so ``-5`` is ``5``), and from one word 0 for 0.
    """
    a = abs(int(seed))
    n = max(1, (a.bit_length() + 31) // 32)
    return [(a >> (32 * i)) & 0xFFFFFFFF for i in range(n)]


def gauss_blocks(u: np.ndarray) -> np.ndarray:
    """Standard normals from uniforms ``u`` (rows: chips; even row length) as ``random.gauss`` pairs them.

    The board draws through this with one row, the batch with one row per chip: the same numpy calls
    on contiguous arrays, element by element the same arithmetic.
    """
    angle = u[:, 0::2] * TWO_PI
    radius = np.sqrt(-2.0 * np.log(1.0 - u[:, 1::2]))
    z = np.empty(u.shape)
    z[:, 0::2] = np.cos(angle) * radius
    z[:, 1::2] = np.sin(angle) * radius
    return z


def gauss_block(rs: np.random.RandomState, block: int = BLOCK) -> np.ndarray:
    """The next ``block`` standard normals of ``rs`` as ``random.gauss`` pairs them (1-D, ``block`` even)."""
    return gauss_blocks(rs.random_sample(block)[None, :])[0]


class BoardNoise:
    """One chip's noise stream with ``random.Random``'s ``gauss(mu, sigma)`` call.

    Parameters
    ----------
    seed
        The board's seed (``SimConfig.seed``).
    block
        Samples per refill (keep :data:`BLOCK` where bit-equality with the batch matters).
    """

    def __init__(self, seed: int, block: int = BLOCK) -> None:
        self._rs = mersenne_twister(seed)
        self.block = block + block % 2
        self._z = np.zeros(0)
        self._k = 0

    def standard(self) -> float:
        """The next standard normal."""
        if self._k >= self._z.size:
            self._z, self._k = gauss_block(self._rs, self.block), 0
        z = float(self._z[self._k])
        self._k += 1
        return z

    def gauss(self, mu: float, sigma: float) -> float:
        """``mu + z * sigma`` with the stream's next ``z`` (as ``random.Random.gauss``)."""
        return mu + self.standard() * sigma

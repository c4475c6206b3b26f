"""The simulated boards' sensor noise: one generator, shared by the single board and the batch.

The noise is ``random.Random(seed).gauss``'s sequence: Python's ``random``
and numpy's legacy ``RandomState`` are the same Mersenne Twister giving the
same 53-bit doubles, so a chip's generator starts from
``random.Random(seed).getstate()``, and ``gauss``'s Box-Muller pairs
(cosine first, then the cached sine) are computed a block at a time.

The uniform draws are exact. The transform's ``log``, ``sin`` and ``cos``
are not the C library's (which ``random.gauss`` calls, and whose results
numpy's SIMD paths change on some CPUs) but fdlibm's algorithms written here
in IEEE ``+ - * /`` and exact bit operations (:func:`log_unit`,
:func:`sincos_turn`), within 1 ulp of the true values. Those operations
round the same on every CPU, and the compiled batch loop does them in the
same order in C (``robustness/c/gauss.c``, vectorised), so the Python board,
the host-compiled firmware's analogue model and the batch draw the same
numbers to the bit on any machine. Against ``random.gauss`` itself (glibc's
libm) about 6 % of the normals differ, by an ulp or two (:data:`GAUSS_ATOL`).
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
#: fdlibm's ``log``/``sin``/``cos`` against the C library's, an ulp or two of values up to ~8.5.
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


def _word(bits: int) -> float:
    """The double with IEEE 754 bit pattern ``bits`` (fdlibm writes its constants as words)."""
    return float(np.uint64(bits).view(np.float64))


#: fdlibm e_log.c: ln 2 in two parts, and the polynomial of log(1 + f) = 2 s + s R(s^2), s = f / (2 + f).
LN2_HI, LN2_LO = _word(0x3FE62E42FEE00000), _word(0x3DEA39EF35793C76)
LG1, LG2, LG3, LG4, LG5, LG6, LG7 = map(
    _word,
    (0x3FE5555555555593, 0x3FD999999997FA04, 0x3FD2492494229359, 0x3FCC71C51D8E78AF,
     0x3FC7466496CB03DE, 0x3FC39A09D078C69F, 0x3FC2F112DF3E5244),
)  # fmt: skip
#: fdlibm e_rem_pio2.c: 2 / pi, and pi / 2 in three parts (33 + 33 + 53 bits).
INV_PIO2, PIO2_1, PIO2_2, PIO2_2T = map(
    _word, (0x3FE45F306DC9C883, 0x3FF921FB54400000, 0x3DD0B4611A600000, 0x3BA3198A2E037073)
)
#: fdlibm k_sin.c and k_cos.c: the kernels' polynomials on [-pi/4, pi/4].
S1, S2, S3, S4, S5, S6 = map(
    _word,
    (0xBFC5555555555549, 0x3F8111111110F8A6, 0xBF2A01A019C161D5, 0x3EC71DE357B1FE7D,
     0xBE5AE5E68A2B9CEB, 0x3DE5D93A5ACFD57C),
)  # fmt: skip
C1, C2, C3, C4, C5, C6 = map(
    _word,
    (0x3FA555555555554C, 0xBF56C16C16C15177, 0x3EFA01A019CB1590, 0xBE927E4F809C52AD,
     0x3E21EE9EBDB4B1C4, 0xBDA8FAE9BE8838D4),
)  # fmt: skip


def log_unit(y: np.ndarray) -> np.ndarray:
    """``log(y)`` for ``y`` in ``(0, 1]`` by fdlibm's algorithm (e_log.c's main formula), within 1 ulp.

    ``y = 2^k m`` with ``m`` in ``[sqrt(2)/2, sqrt(2))`` by bit operations, then
    ``k ln2 + log(m)`` from the polynomial. Every step is an IEEE operation or
    exact, in the order ``c/gauss.c``'s ``gs_log_unit`` does them.
    """
    b = np.asarray(y, dtype=np.float64).view(np.int64)
    hx = b >> 32
    k = (hx >> 20) - 1023
    hx = hx & 0xFFFFF
    i = (hx + 0x95F64) & 0x100000  # m > ~sqrt(2): take y / 2 and k + 1
    x = (((hx | (i ^ 0x3FF00000)) << 32) | (b & 0xFFFFFFFF)).view(np.float64)
    k = k + (i >> 20)
    f = x - 1.0
    s = f / (2.0 + f)
    dk = k.astype(np.float64)
    z = s * s
    w = z * z
    t1 = w * (LG2 + w * (LG4 + w * LG6))
    t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    return dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f)


def sincos_turn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sin(x), cos(x))`` for ``x`` in ``[0, 2 pi)`` by fdlibm's algorithms, within 1 ulp.

    The quadrant ``n = rint(2 x / pi)``, ``x - n pi/2`` as a head and a tail
    (e_rem_pio2.c's medium case, both iterations: good to ~118 bits), then the
    kernels k_sin.c and k_cos.c (its ``qx`` split as a select), then the
    quadrant's signs and swap. In the order ``c/gauss.c``'s ``gs_sincos`` does them.
    """
    fn = np.rint(x * INV_PIO2)
    t = x - fn * PIO2_1  # exact: fn <= 4 and PIO2_1 has 33 bits
    w = fn * PIO2_2
    r = t - w
    w = fn * PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    v = z * y0
    rs = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))
    sn = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * S1)
    rc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    ax = np.abs(y0)
    quarter = (((ax.view(np.int64) >> 32) - 0x200000) << 32).view(np.float64)  # ~|y0| / 4, low word 0
    qx = np.where(ax < 0.3, 0.0, np.where(ax > 0.78125, 0.28125, quarter))
    hz = 0.5 * z - qx
    a = 1.0 - qx
    cs = a - (hz - (z * rc - y0 * y1))
    q1, q2, q3 = fn == 1.0, fn == 2.0, fn == 3.0
    sin = np.where(q1, cs, np.where(q2, -sn, np.where(q3, -cs, sn)))
    cos = np.where(q1, -sn, np.where(q2, -cs, np.where(q3, sn, cs)))
    return sin, cos


def gauss_blocks(u: np.ndarray) -> np.ndarray:
    """Standard normals from uniforms ``u`` (rows: chips; even row length) as ``random.gauss`` pairs them.

    ``angle = u0 * 2 pi``, ``radius = sqrt(-2 log(1 - u1))``, then ``cos(angle) * radius`` and
    ``sin(angle) * radius``, with :func:`log_unit` and :func:`sincos_turn`: the same numbers on any
    CPU, and the compiled loop's (``c/gauss.c``) to the bit.
    """
    angle = u[:, 0::2] * TWO_PI
    radius = np.sqrt(-2.0 * log_unit(1.0 - u[:, 1::2]))
    sin, cos = sincos_turn(angle)
    z = np.empty(u.shape)
    z[:, 0::2] = cos * radius
    z[:, 1::2] = sin * radius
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

"""The Hammerstein model structure and its symbolic building blocks.

The structure follows eqs. (7)-(13) of the paper:

* ``u = v**2`` (``input: v2``, heater power is v^2/R), ``u = v`` (``input: v``) or
  ``u = P``, the heater power in mW that the board measures (``input: power``,
  ``P = 1000 v^2 / R(T)`` from the film's resistance, see :mod:`.film`);
* ``q = u + p1 u^2 + ... + p_{m-1} u^m`` (static input nonlinearity, order ``m``);
* ``dx/dt = A x + B q``, ``y = C x`` with the observer-canonical

  ``A = [[0 ... 0 -a_n], [1 0 ... -a_{n-1}], ..., [0 ... 1 -a_1]]``,
  ``B = [b_n ... b_1]^T``, ``C = [0 ... 0 1]``, i.e.
  ``y(s)/q(s) = (b1 s^{n-1} + ... + bn) / (s^n + a1 s^{n-1} + ... + an)``.

``zero: false`` fixes ``b1 .. b_{n-1}`` at zero (a transfer function without
zeros). ``delay: d`` (whole samples, default 0) is an input dead time: the
linear part sees ``q(v_{k-d})`` (a transport delay between heater and sensor,
as on a hot-air rig); it is an integer, not a parameter of ``theta``.

Everything here works on CasADi symbols as well as on numbers, so the
same expressions serve simulation, identification, tuning and code generation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from ..deprecation import renamed_method
from ..errors import ConfigError

InputKind = Literal["v2", "v", "power"]
INPUT_KINDS: tuple[str, ...] = ("v2", "v", "power")
#: How each input kind is written in labels and reports.
INPUT_LABELS: dict[str, str] = {"v2": "v^2", "v": "v", "power": "P"}


@dataclass(frozen=True)
class Structure:
    """Orders and options of a Hammerstein model.

    Parameters
    ----------
    n
        Order of the linear dynamics (number of states), ``n >= 1``.
    m
        Order of the input polynomial, ``m >= 1`` (``m = 1`` is linear in u).
    input
        ``"v2"`` for ``u = v**2`` (the paper's choice), ``"v"`` for ``u = v``, or
        ``"power"`` for ``u = P`` in mW (the model is then driven by the power
        sequence itself: its "voltage" argument in simulation is ``P``).
    zero
        ``True`` keeps ``b1 .. b_{n-1}`` free (zeros allowed); ``False`` fixes
        them at zero.
    delay
        Input dead time in whole samples, ``>= 0`` (a chip: 0).
    """

    n: int = 2
    m: int = 2
    input: InputKind = "v2"
    zero: bool = True
    delay: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ConfigError(f"structure.n = {self.n!r}: expected an integer >= 1")
        if isinstance(self.m, bool) or not isinstance(self.m, int) or self.m < 1:
            raise ConfigError(f"structure.m = {self.m!r}: expected an integer >= 1")
        if self.input not in INPUT_KINDS:
            raise ConfigError(f"structure.input = {self.input!r}: expected one of {', '.join(INPUT_KINDS)}")
        if not isinstance(self.zero, bool):
            raise ConfigError(f"structure.zero = {self.zero!r}: expected true or false")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise ConfigError(f"structure.delay = {self.delay!r}: expected a whole number of samples >= 0")

    # -- parameter bookkeeping ------------------------------------------------
    @property
    def a_names(self) -> tuple[str, ...]:
        """Denominator coefficients ``a1 .. an``."""
        return tuple(f"a{i}" for i in range(1, self.n + 1))

    @property
    def b_names(self) -> tuple[str, ...]:
        """Free numerator coefficients (``b1 .. bn``, or only ``bn`` without a zero)."""
        if self.zero:
            return tuple(f"b{i}" for i in range(1, self.n + 1))
        return (f"b{self.n}",)

    @property
    def fixed_zero_names(self) -> tuple[str, ...]:
        """Numerator coefficients fixed at 0 by ``zero: false``."""
        return () if self.zero else tuple(f"b{i}" for i in range(1, self.n))

    @property
    def p_names(self) -> tuple[str, ...]:
        """Polynomial coefficients ``p1 .. p_{m-1}``."""
        return tuple(f"p{i}" for i in range(1, self.m))

    @property
    def param_names(self) -> tuple[str, ...]:
        """All free parameters, in the order of the parameter vector ``theta``."""
        return self.a_names + self.b_names + self.p_names

    @property
    def n_params(self) -> int:
        """Number of free parameters."""
        return len(self.param_names)

    def label(self) -> str:
        """Short text such as ``n=2, m=2, u=v^2, zero``."""
        u = INPUT_LABELS[self.input]
        text = f"n={self.n}, m={self.m}, u={u}, {'zero' if self.zero else 'no zero'}"
        return text + (f", delay={self.delay}" if self.delay else "")

    as_dict = renamed_method("as_dict", "to_dict")

    def to_dict(self) -> dict[str, object]:
        """The YAML form ``{n, m, input, zero}`` (plus ``delay`` when it is not 0)."""
        out: dict[str, object] = {"n": self.n, "m": self.m, "input": self.input, "zero": self.zero}
        if self.delay:
            out["delay"] = self.delay
        return out

    def with_delay(self, delay: int) -> Structure:
        """The same structure with another input dead time."""
        return Structure(self.n, self.m, self.input, self.zero, delay)

    def linear_core(self) -> Structure:
        """The structure the CasADi functions are built for: input ``v`` (fed ``u``), no delay.

        Identification feeds ``u = u_of_v(v)`` already shifted by the delay, so
        structures that differ only in ``input`` or ``delay`` share one set of
        built functions.
        """
        return Structure(self.n, self.m, "v", self.zero, 0)

    def delayed(self, signal):
        """``signal`` shifted by :attr:`delay` samples, its first value held before ``t_0``."""
        x = np.asarray(signal, dtype=float).ravel()
        if not self.delay or x.size == 0:
            return x
        d = min(self.delay, x.size)
        return np.concatenate([np.full(d, x[0]), x[: x.size - d]])

    # -- symbolic pieces (work on casadi SX/MX or on plain numbers) ------------
    def split(self, theta: ca.SX | ca.MX | ca.DM) -> tuple[list, list, list]:
        """Split a parameter vector into ``(a, b, p)`` lists.

        ``b`` always has ``n`` entries ``b1 .. bn``; fixed ones are 0.
        """
        n, na = self.n, self.n
        a = [theta[i] for i in range(na)]
        if self.zero:
            b = [theta[na + i] for i in range(n)]
            off = na + n
        else:
            b = [0] * (n - 1) + [theta[na]]
            off = na + 1
        p = [theta[off + i] for i in range(self.m - 1)]
        return a, b, p

    def state_space(self, theta: ca.SX | ca.MX | ca.DM) -> tuple[ca.SX, ca.SX, ca.DM]:
        """Observer-canonical ``(A, B, C)`` of eqs. (11)-(13) as CasADi matrices."""
        a, b, _ = self.split(theta)
        n = self.n
        sym = ca.MX if isinstance(theta, ca.MX) else ca.SX
        A = sym.zeros(n, n)
        for i in range(1, n):
            A[i, i - 1] = 1
        for i in range(n):
            A[i, n - 1] = -a[n - 1 - i]  # last column: -an ... -a1
        B = sym.zeros(n, 1)
        for i in range(n):
            B[i] = b[n - 1 - i]  # bn ... b1
        C = ca.DM.zeros(1, n)
        C[n - 1] = 1
        return A, B, C

    def u_of_v(self, v):
        """The model input ``u`` for the drive ``v`` (a voltage; the power itself for ``input: power``)."""
        return v * v if self.input == "v2" else v

    def q_of_u(self, u, theta):
        """The polynomial ``q = u + p1 u^2 + ... + p_{m-1} u^m`` (Horner form)."""
        _, _, p = self.split(theta)
        acc = 0
        for coeff in reversed(p):
            acc = (acc + coeff) * u
        return u * (1 + acc)

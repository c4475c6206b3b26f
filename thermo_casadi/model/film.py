"""The heater film's resistance law, as the model sees it (``input: power``).

The chip's Pt film is heater and sensor at once, so the board knows its
resistance at every sample: ``R(T) = R0 (1 + A T + B T^2)`` (Callendar-Van
Dusen above 0 C). A model with ``input: power`` is driven by the heater power
``P = 1000 v^2 / R(T)`` in mW and carries these coefficients, so a controller
can invert it exactly: ``v = sqrt(P R(T_measured) / 1000)``.

The formulas work on numbers and on CasADi symbols alike (no branches).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError

#: mW per W: the power input is in mW so its coefficients are of order one.
MW_PER_W = 1000.0


@dataclass(frozen=True)
class Film:
    """Callendar-Van Dusen coefficients of the heater/sensor film (above 0 C).

    Parameters
    ----------
    r0_ohm
        Resistance at 0 C.
    a_per_c, b_per_c2
        Linear and quadratic coefficients.
    """

    r0_ohm: float
    a_per_c: float
    b_per_c2: float

    def __post_init__(self) -> None:
        for key in ("r0_ohm", "a_per_c", "b_per_c2"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"film.{key} = {value!r}: expected a finite number")
        if self.r0_ohm <= 0 or self.a_per_c <= 0:
            raise ConfigError(
                f"film r0_ohm = {self.r0_ohm!r}, a_per_c = {self.a_per_c!r}: expected both > 0 "
                "(a platinum film's resistance rises with temperature)"
            )

    def resistance(self, t_c: Any) -> Any:
        """``R(T)`` in ohm (numbers, numpy arrays or CasADi expressions)."""
        return self.r0_ohm * (1 + self.a_per_c * t_c + self.b_per_c2 * t_c * t_c)

    def power_mw(self, v: Any, t_c: Any) -> Any:
        """Heater power ``1000 v^2 / R(T)`` in mW for voltage ``v`` at film temperature ``t_c``."""
        return MW_PER_W * v * v / self.resistance(t_c)

    def voltage_for(self, power_mw: Any, t_c: Any) -> Any:
        """The exact inverse: ``v = sqrt(P R(T) / 1000)`` (``P >= 0``)."""
        if isinstance(power_mw, int | float | np.ndarray):
            return np.sqrt(np.maximum(power_mw, 0.0) * self.resistance(t_c) / MW_PER_W)
        import casadi as ca

        return ca.sqrt(ca.fmax(power_mw, 0) * self.resistance(t_c) / MW_PER_W)

    def as_dict(self) -> dict[str, float]:
        """The YAML form ``{r0_ohm, a_per_c, b_per_c2}``."""
        return {
            "r0_ohm": float(self.r0_ohm),
            "a_per_c": float(self.a_per_c),
            "b_per_c2": float(self.b_per_c2),
        }


def film_from_columns(temperature_c: np.ndarray, film_ohm: np.ndarray) -> Film:
    """Least-squares ``R0, A, B`` from a record's ``temperature_c`` and ``film_ohm`` columns.

    The board computes both from the same ADC code through its calibration,
    so the points lie on the calibration's curve and the fit returns it (to
    rounding) whenever the record spans more than a few degrees.

    Raises
    ------
    ConfigError
        If the record spans less than 5 C (the coefficients are then not determined).
    """
    t = np.asarray(temperature_c, dtype=float)
    r = np.asarray(film_ohm, dtype=float)
    ok = np.isfinite(t) & np.isfinite(r)
    t, r = t[ok], r[ok]
    if t.size < 3 or np.ptp(t) < 5.0:
        raise ConfigError(
            "film_ohm column: the record spans less than 5 C, too little to determine R0, A and B; "
            "record the dataset with the heater moving the temperature"
        )
    c2, c1, c0 = np.polyfit(t, r, 2)
    return Film(r0_ohm=float(c0), a_per_c=float(c1 / c0), b_per_c2=float(c2 / c0))

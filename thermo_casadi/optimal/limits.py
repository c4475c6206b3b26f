"""The physical limit of a transition: the public entry points.

:func:`transition_limit` solves the four minimum-time problems of one
transition (band / exact terminal steady state, on the sample grid and
continuous in time); :func:`minimum_times` gives the sample-grid band times
of several transitions, cached per model, heater limit, band and sample time,
so a PCR run report pays for them once.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ..deprecation import renamed_fields, renamed_kwargs
from ..errors import ConfigError
from ..model import HammersteinModel
from .continuous import ContinuousSolution, solve_continuous
from .grid import GridProblem, GridSolution

#: The six transitions between the PCR temperatures, in the order of paper Fig. 10.
PCR_TRANSITIONS: tuple[tuple[float, float], ...] = (
    (55.0, 95.0),
    (95.0, 55.0),
    (55.0, 72.0),
    (72.0, 95.0),
    (95.0, 72.0),
    (72.0, 55.0),
)

#: Default tail in s during which the temperature must stay in the band.
TAIL_S = 16.0
#: Longest transition searched for, in s.
MAX_S = 30.0


@renamed_fields({"v_max": "v_max_v"})
@dataclass(frozen=True)
class LimitOptions:
    """What limits a transition, and how far the search looks.

    Attributes
    ----------
    v_max_v
        Heater limit in V (``0 <= v <= v_max_v``).
    band_c
        Half width of the band to enter and stay in, C.
    dt_s
        Sample time of the grid problems and of the tail, s.
    tail_s
        How long the temperature must stay in the band after entering it, s.
    slew_v_per_s
        Optional heater slew limit in V/s (``None``: none).
    max_s
        Longest transition searched for, s.
    continuous
        Also solve the free-final-time problems (IPOPT).
    """

    v_max_v: float = 3.5
    band_c: float = 0.5
    dt_s: float = 0.055
    tail_s: float = TAIL_S
    slew_v_per_s: float | None = None
    max_s: float = MAX_S
    continuous: bool = True

    def __post_init__(self) -> None:
        for key in ("v_max_v", "band_c", "dt_s", "tail_s", "max_s"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"{key} = {value!r}: expected a finite number")
            if value <= 0:
                raise ConfigError(f"{key} = {value!r}: expected a number > 0")
        if self.slew_v_per_s is not None and not (math.isfinite(self.slew_v_per_s) and self.slew_v_per_s > 0):
            raise ConfigError(f"slew_v_per_s = {self.slew_v_per_s!r}: expected a number > 0 (V/s) or none")


@dataclass(frozen=True)
class TransitionLimit:
    """The four minimum times of one transition and their optimal heater profiles.

    Attributes
    ----------
    from_c, to_c
        Start (a steady state) and target temperature.
    options
        The limits used.
    grid_band, grid_exact
        Sample-grid optima: enter and stay in the band; reach the steady state exactly.
    continuous_band, continuous_exact
        Free-final-time optima (``None`` when not requested).
    """

    from_c: float
    to_c: float
    options: LimitOptions
    grid_band: GridSolution
    grid_exact: GridSolution
    continuous_band: ContinuousSolution | None
    continuous_exact: ContinuousSolution | None

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers (times in s, profiles as lists)."""

        def grid(sol: GridSolution) -> dict[str, Any]:
            return {
                "time_s": sol.time_s,
                "samples": sol.samples,
                "lp_solves": sol.lp_solves,
                "t_s": sol.t_s[:-1],
                "voltage_v": sol.voltage_v,
                "q": sol.q,
                "temperature_c": sol.temperature_c,
            }

        def cont(sol: ContinuousSolution | None) -> dict[str, Any] | None:
            if sol is None:
                return None
            return {
                "time_s": sol.time_s,
                "success": sol.success,
                "iterations": sol.iterations,
                "t_s": sol.t_s,
                "voltage_v": sol.voltage_v,
                "q": sol.q,
                "node_t_s": sol.node_t_s,
                "temperature_c": sol.temperature_c,
            }

        return {
            "from_c": self.from_c,
            "to_c": self.to_c,
            "band_c": self.options.band_c,
            "min_time_band_s": self.grid_band.time_s,
            "min_time_exact_s": self.grid_exact.time_s,
            "continuous_band_s": None if self.continuous_band is None else self.continuous_band.time_s,
            "continuous_exact_s": None if self.continuous_exact is None else self.continuous_exact.time_s,
            "grid_band": grid(self.grid_band),
            "grid_exact": grid(self.grid_exact),
            "continuous_band": cont(self.continuous_band),
            "continuous_exact": cont(self.continuous_exact),
        }


def transition_limit(
    model: HammersteinModel, from_c: float, to_c: float, options: LimitOptions | None = None
) -> TransitionLimit:
    """Minimum-time transition from the steady state at ``from_c`` to ``to_c``.

    Parameters
    ----------
    model
        The Hammerstein model of the chip.
    from_c, to_c
        Temperatures in C; both must be holdable with ``0 <= v <= v_max_v``.
    options
        Heater limit, band, sample time, tail, slew (default :class:`LimitOptions`).

    Returns
    -------
    TransitionLimit

    Raises
    ------
    ThermoCasadiError
        If a temperature cannot be held or the target is not reachable within ``max_s``.
    """
    opt = options or LimitOptions()
    problem = GridProblem(model, opt.v_max_v, opt.dt_s, opt.slew_v_per_s)
    band = problem.band(from_c, to_c, opt.band_c, opt.tail_s, opt.max_s)
    exact = problem.exact(from_c, to_c, opt.max_s)
    c_band = c_exact = None
    if opt.continuous:
        m = problem.model
        c_band = solve_continuous(
            m,
            from_c,
            to_c,
            opt.v_max_v,
            band,
            band_c=opt.band_c,
            tail_s=opt.tail_s,
            slew_v_per_s=opt.slew_v_per_s,
        )
        c_exact = solve_continuous(
            m, from_c, to_c, opt.v_max_v, exact, band_c=None, slew_v_per_s=opt.slew_v_per_s
        )
    return TransitionLimit(float(from_c), float(to_c), opt, band, exact, c_band, c_exact)


def _model_key(model: HammersteinModel) -> tuple:
    return (model.structure, tuple(model.theta.tolist()), float(model.ambient_c))


_CACHE: dict[tuple, float] = {}


@renamed_kwargs({"v_max": "v_max_v"})
def minimum_times(
    model: HammersteinModel,
    pairs: Iterable[tuple[float, float]] = PCR_TRANSITIONS,
    v_max_v: float = 3.5,
    band_c: float = 0.5,
    dt_s: float = 0.055,
    tail_s: float = TAIL_S,
) -> dict[tuple[float, float], float]:
    """Sample-grid minimum times to enter ``+-band_c`` of the target and stay there.

    Cached per ``(model, v_max_v, band_c, dt_s, tail_s)`` and transition, so a
    report that asks for the same transitions again pays nothing.

    Parameters
    ----------
    model
        The Hammerstein model.
    pairs
        ``(from_c, to_c)`` transitions (default: the six PCR transitions).
    v_max_v, band_c, dt_s, tail_s
        Heater limit (V), band (C), sample time (s), tail (s).

    Returns
    -------
    dict
        ``{(from_c, to_c): seconds}``.
    """
    LimitOptions(v_max_v=v_max_v, band_c=band_c, dt_s=dt_s, tail_s=tail_s)  # validates
    out: dict[tuple[float, float], float] = {}
    problem: GridProblem | None = None
    for a, b in pairs:
        key = (
            _model_key(model),
            float(v_max_v),
            float(band_c),
            float(dt_s),
            float(tail_s),
            float(a),
            float(b),
        )
        if key not in _CACHE:
            problem = problem or GridProblem(model, v_max_v, dt_s)
            _CACHE[key] = problem.band(float(a), float(b), band_c, tail_s, MAX_S).time_s
        out[(float(a), float(b))] = _CACHE[key]
    return out

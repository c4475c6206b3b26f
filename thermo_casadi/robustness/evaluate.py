"""Per-chip figures of a batch run, and the spec a chip must meet.

Every figure comes from the run's log through :func:`thermo_casadi.pcr.metrics.run_metrics`
(the definitions of ``docs/pcr.md``), over the program's transitions (the
warm-up from ambient left out):

``overshoot_c``
    worst overshoot;
``hold_error_c``
    worst absolute error from ``spec.hold_after_s`` after each transition
    started to its end (the paper's "+-0.1 C" figure; 3 s by default);
``hold_error_min_time_c``
    worst absolute error from the transition's minimum time (the physical
    limit on the controller's model, :func:`~thermo_casadi.optimal.limits.minimum_times`)
    + 1 s to its end;
``settling_ratio``
    worst settling time (``+-band``) over that minimum time;
``cycle_time_s``
    time from the start of the first program transition to the start of the
    last step (for ``paper_fig10``: the six transitions and their holds).

A chip is **in spec** when its run completed, every transition settled,
``overshoot_c <= spec.max_overshoot_c`` and ``hold_error_c <= spec.max_hold_error_c``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..pcr.metrics import run_metrics

#: Extra time after the minimum time before the hold error counts.
MIN_TIME_MARGIN_S = 1.0


@dataclass(frozen=True)
class Spec:
    """What a chip must meet (default: the paper's: overshoot <= 0.8 C, +-0.1 C from 3 s after a step).

    Attributes
    ----------
    max_overshoot_c
        Largest overshoot allowed, in C.
    max_hold_error_c
        Largest hold error allowed, in C.
    hold_after_s
        Delay after each transition starts from which the hold error counts.
    """

    max_overshoot_c: float = 0.8
    max_hold_error_c: float = 0.1
    hold_after_s: float = 3.0

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if isinstance(value, bool) or not isinstance(value, int | float) or not (0 <= value < np.inf):
                raise ConfigError(f"spec {key} = {value!r}: expected a finite number >= 0")


SPEC_ALIASES = {"overshoot": "max_overshoot_c", "hold": "max_hold_error_c", "after": "hold_after_s"}


def parse_spec(text: str, base: Spec | None = None) -> Spec:
    """``"overshoot=0.8,hold=0.1,after=3"`` (any subset) -> :class:`Spec`."""
    values = asdict(base or Spec())
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, raw = part.partition("=")
        name = SPEC_ALIASES.get(key.strip(), key.strip())
        if not sep or name not in values:
            raise ConfigError(
                f"--spec {text!r}: {part!r}: expected KEY=VALUE with KEY one of {', '.join(SPEC_ALIASES)}"
            )
        try:
            values[name] = float(raw)
        except ValueError:
            raise ConfigError(f"--spec {text!r}: {key} = {raw!r}: expected a number") from None
    return Spec(**values)


def chip_figures(
    log: Mapping[str, np.ndarray],
    status: str,
    spec: Spec,
    min_times: Mapping[tuple[float, float], float],
    band_c: float = 0.5,
) -> dict[str, Any]:
    """The figures of one chip's run (JSON-ready), ``in_spec`` included.

    Parameters
    ----------
    log
        The chip's log columns (``t_s``, ``target_c``, ``temperature_c``, ``voltage_v``).
    status
        ``completed`` or ``tripped``.
    spec
        What the chip must meet.
    min_times
        ``{(from_c, to_c): seconds}`` on the controller's model.
    band_c
        Settling band in C.

    Returns
    -------
    dict
        See the module docstring.
    """
    metrics = run_metrics(log, band=band_c, error_after_s=spec.hold_after_s)
    program = [s for s in metrics["transitions"] if not s["warmup"]]
    t = np.asarray(log["t_s"], dtype=float)
    temp = np.asarray(log["temperature_c"], dtype=float)
    late_errors, ratios = [], []
    for s in program:
        t_min = min_times.get((s["from_c"], s["to_c"]))
        if t_min is None:
            continue
        if s["settle_s"] is not None and t_min > 0:
            ratios.append(s["settle_s"] / t_min)
        a = s["t_start_s"]
        window = (t >= a + t_min + MIN_TIME_MARGIN_S - 1e-9) & (t < a + s["duration_s"] - 1e-9)
        if window.any():
            late_errors.append(float(np.max(np.abs(temp[window] - s["to_c"]))))
    run = metrics["run"]
    overshoot = run["worst_overshoot_c"]
    hold = run["worst_error_after_s_c"]
    starts = [s["t_start_s"] for s in program]
    in_spec = bool(
        status == "completed"
        and program
        and run["unsettled_transitions"] == 0
        and overshoot is not None
        and overshoot <= spec.max_overshoot_c
        and hold is not None
        and hold <= spec.max_hold_error_c
    )
    return {
        "status": status,
        "in_spec": in_spec,
        "overshoot_c": overshoot,
        "hold_error_c": hold,
        "hold_error_min_time_c": max(late_errors) if late_errors else None,
        "settling_ratio": max(ratios) if ratios else None,
        "cycle_time_s": (starts[-1] - starts[0]) if len(starts) > 1 else None,
        "mean_heating_c_per_s": run["mean_heating_c_per_s"],
        "mean_cooling_c_per_s": run["mean_cooling_c_per_s"],
        "unsettled_transitions": run["unsettled_transitions"],
        "samples": run["samples"],
    }


def program_pairs(targets: list[float]) -> list[tuple[float, float]]:
    """The program's transitions ``(from, to)`` from its step targets in order (repeats dropped)."""
    pairs = []
    for a, b in itertools.pairwise(targets):
        if a != b and (a, b) not in pairs:
            pairs.append((a, b))
    return pairs

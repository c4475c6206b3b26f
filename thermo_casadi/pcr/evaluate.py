"""Closed-loop evaluation of a controller on a model-backed plant against the time-optimal limit.

:class:`ModelPlantBoard` is a lock-step board on a Hammerstein model with
Gaussian measurement noise (the shape the loop expects of a board), keeping
the noise-free temperature so metrics can be computed on what the chip
really did as well as on what was measured. :func:`limit_ratios` puts a
run's metrics next to :func:`~thermo_casadi.optimal.limits.minimum_times`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..board.driver import Reading
from ..deprecation import renamed_fields, renamed_kwargs
from ..model import HammersteinModel
from ..optimal.limits import minimum_times
from .metrics import transition_metrics


@renamed_fields({"v_max": "v_max_v"})
@dataclass
class ModelPlantBoard:
    """Lock-step board on a model, with the timing of :mod:`thermo_casadi.board.simulated`.

    ``exchange(v)`` reads the temperature ``y_k`` and then holds ``v`` over
    the coming sample (set DAC, read ADC, the plant moves on). No DAC/ADC
    quantisation or line: this isolates the controller.

    Parameters
    ----------
    plant
        The plant's model (may differ from the controller's).
    v_max_v
        The power stage's limit; commands are clipped to ``[0, v_max_v]``.
    noise_c
        Standard deviation of the measurement noise, C.
    seed
        Seed of the noise generator (runs are reproducible).
    start_c
        Initial temperature (a steady state); default: the plant's ambient.
    """

    plant: HammersteinModel
    v_max_v: float = 3.5
    noise_c: float = 0.0
    seed: int = 0
    start_c: float | None = None
    true_temperature_c: list[float] = field(default_factory=list)
    applied_v: list[float] = field(default_factory=list)
    samples: int = 0

    def __post_init__(self) -> None:
        self.Ad, self.Bd = self.plant.discretise()
        self.Bd = self.Bd.ravel()
        self.C = np.asarray(self.plant.state_space()[2]).ravel()
        self.rng = np.random.default_rng(self.seed)
        self.x = np.zeros(self.plant.structure.n)
        q0 = 0.0
        if self.start_c is not None:
            A, B, _ = self.plant.state_space()
            q0 = (self.start_c - self.plant.ambient_c) / self.plant.dc_gain()
            self.x = np.linalg.solve(-A, B.ravel() * q0)
        # a plant with a dead time: the heat of the last `delay` commands is still on its way
        self._in_transit = [q0] * self.plant.structure.delay

    def exchange(self, voltage_v: float) -> Reading:
        """Read the temperature now, then hold ``voltage_v`` over the coming sample."""
        v = min(max(float(voltage_v), 0.0), self.v_max_v)
        true = float(self.C @ self.x) + self.plant.ambient_c
        self.true_temperature_c.append(true)
        self.applied_v.append(v)
        self._in_transit.append(float(self.plant.q_of_v(v)))
        self.x = self.Ad @ self.x + self.Bd * self._in_transit.pop(0)
        noise = float(self.rng.normal(0.0, self.noise_c)) if self.noise_c else 0.0
        self.samples += 1
        return Reading.of_model(true + noise, v, k=self.samples - 1, dt_s=self.plant.dt_s)

    def set_voltage(self, voltage_v: float) -> None:
        """Nothing to do in lock-step: the next exchange applies it."""

    def heater_off(self) -> None:
        """The next sample starts with the heater off."""

    def set_fan(self, on: bool) -> None:
        """The model has no fan input."""


@renamed_kwargs({"v_max": "v_max_v"})
def limit_ratios(
    log: dict[str, np.ndarray],
    model: HammersteinModel,
    v_max_v: float,
    band_c: float,
    *,
    true_temperature_c: np.ndarray | None = None,
    hold_factor: float = 1.25,
    skip_first: bool = True,
    final_s: float = 2.0,
) -> list[dict[str, Any]]:
    """Per transition: settling time within ``+-band_c`` vs the minimum time, overshoot and hold error.

    Parameters
    ----------
    log
        Run log columns (``t_s``, ``target_c``, ``temperature_c``).
    model
        The model whose physical limit the run is compared with (the plant's).
    v_max_v, band_c
        Heater limit and band of the limit and of the settling time.
    true_temperature_c
        Noise-free plant temperature per logged sample (simulation only).
    hold_factor
        ``hold_error_c`` is the largest error from ``hold_factor`` x the
        minimum time after the step to the end of the segment.
    skip_first
        Leave out the first segment (from the starting temperature).
    final_s
        ``final_error_c``: mean error over the last ``final_s`` of the segment
        (a steady offset shows here).
    """
    t = np.asarray(log["t_s"], dtype=float)
    target = np.asarray(log["target_c"], dtype=float)
    measured = np.asarray(log["temperature_c"], dtype=float)
    starts = np.concatenate([[0], np.flatnonzero(np.abs(np.diff(target)) > 1e-9) + 1])
    ends = np.append(starts[1:], t.size)
    pairs = [(float(target[a - 1]), float(target[a])) for a in starts if a > 0]
    limits = minimum_times(model, pairs, v_max_v=v_max_v, band_c=band_c, dt_s=model.dt_s)
    rows = []
    for a, b in zip(starts, ends, strict=True):
        if a == 0 and skip_first:
            continue
        t0c, t1c = float(target[a - 1]), float(target[a])
        t_min = limits[(t0c, t1c)]
        seg_t = t[a:b]
        m = transition_metrics(seg_t, measured[a:b], t0c, t1c, band=band_c)
        late = seg_t >= seg_t[0] + hold_factor * t_min - 1e-9
        final = seg_t >= seg_t[-1] - final_s + 1e-9
        row = {
            "from_c": t0c,
            "to_c": t1c,
            "min_time_s": t_min,
            "settle_s": m["settle_s"],
            "ratio": None if m["settle_s"] is None else m["settle_s"] / t_min,
            "overshoot_c": m["overshoot_c"],
            "hold_error_c": float(np.max(np.abs(measured[a:b][late] - t1c))),
            "final_error_c": float(np.mean(measured[a:b][final] - t1c)),
        }
        if true_temperature_c is not None:
            true = np.asarray(true_temperature_c, dtype=float)[a:b]
            mt = transition_metrics(seg_t, true, t0c, t1c, band=band_c)
            row.update(
                {
                    "settle_true_s": mt["settle_s"],
                    "ratio_true": None if mt["settle_s"] is None else mt["settle_s"] / t_min,
                    "overshoot_true_c": mt["overshoot_c"],
                    "hold_error_true_c": float(np.max(np.abs(true[late] - t1c))),
                    "final_error_true_c": float(np.mean(true[final] - t1c)),
                }
            )
        rows.append(row)
    return rows

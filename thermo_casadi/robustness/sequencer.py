"""The PCR sequencer for a batch of chips: one program, one set-point state per chip.

:class:`BatchSequencer` is :class:`~thermo_casadi.pcr.sequencer.ProgramSequencer`
run for ``N`` chips at once on arrays: the same flattened steps, the same
hold-start rule (:func:`~thermo_casadi.pcr.sequencer.hold_may_start`), the
same ramp (:func:`~thermo_casadi.pcr.sequencer.ramp_toward`), the same order
of "enter, check done, advance the set point" within one sample. Nobody is
there to resume a pause step, so pauses are left at once (as
``ProgramSequencer(auto_resume=True)``), and a final ``hold_s: 0`` step lasts
``final_hold_s``. The test ``tests/test_robustness_batch.py`` checks it
against the single-chip path sample by sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..pcr.program import Program
from ..pcr.sequencer import hold_may_start, ramp_toward


@dataclass(frozen=True)
class BatchCommand:
    """Set points of one sample for every chip (``active`` False: that chip's program is done).

    Attributes
    ----------
    setpoint_c, target_c
        Set point and step target per chip, shape ``(N,)``.
    step
        Index of the running step per chip (``-1`` when done).
    active
        Whether the chip still runs.
    """

    setpoint_c: np.ndarray
    target_c: np.ndarray
    step: np.ndarray
    active: np.ndarray


class BatchSequencer:
    """Set point source for ``n`` chips running one program.

    Parameters
    ----------
    program
        The PCR program.
    n
        Number of chips.
    final_hold_s
        How long the final ``hold_s: 0`` step lasts (a batch must end).
    """

    def __init__(self, program: Program, n: int, *, final_hold_s: float = 10.0) -> None:
        if not (final_hold_s is not None and np.isfinite(final_hold_s) and final_hold_s >= 0):
            raise ConfigError(f"final_hold_s = {final_hold_s!r}: a batch needs a finite final hold >= 0 s")
        steps = program.flatten()
        self.band = program.hold_band_c
        self.target = np.array([s.temperature_c for s in steps], dtype=float)
        self.ramp = np.array([np.nan if s.ramp_c_per_s is None else s.ramp_c_per_s for s in steps])
        self.hold = np.array([final_hold_s if s.final_hold else s.hold_s for s in steps], dtype=float)
        self.pause = np.array([s.pause is not None for s in steps], dtype=bool)
        self.n_steps = len(steps)
        self.index = np.zeros(n, dtype=np.int64)
        self.entered = np.zeros(n, dtype=bool)
        self.setpoint = np.full(n, np.nan)
        self.hold_start = np.full(n, np.nan)
        self.last_t = np.zeros(n)
        self.finished = np.zeros(n, dtype=bool)

    def update(self, t_s: float, temperature_c: np.ndarray, running: np.ndarray) -> BatchCommand:
        """Set points for the sample at ``t_s`` for the chips in ``running`` (others are left alone)."""
        dt = np.where(self.entered, t_s - self.last_t, 0.0)
        self.last_t = np.where(running, t_s, self.last_t)
        for _ in range(self.n_steps + 1):  # a sample may finish several steps (zero holds, pauses)
            over = running & ~self.finished & (self.index >= self.n_steps)
            self.finished |= over
            live = running & ~self.finished
            j = np.minimum(self.index, self.n_steps - 1)
            target = self.target[j]
            enter = live & ~self.entered
            if enter.any():
                self.entered |= enter
                self.hold_start = np.where(enter, np.nan, self.hold_start)
                first = enter & np.isnan(self.setpoint)
                start = np.where(np.isnan(self.ramp[j]), target, temperature_c)
                self.setpoint = np.where(first, start, self.setpoint)
            waiting = live & ~self.pause[j] & np.isnan(self.hold_start)
            begins = waiting & hold_may_start(self.setpoint, target, temperature_c, self.band)
            self.hold_start = np.where(begins, t_s, self.hold_start)
            with np.errstate(invalid="ignore"):
                done = live & (self.pause[j] | (t_s - self.hold_start >= self.hold[j]))
            if not done.any():
                break
            self.index += done
            self.entered &= ~done
        live = running & ~self.finished
        j = np.minimum(self.index, self.n_steps - 1)
        target = self.target[j]
        ramped = ramp_toward(self.setpoint, target, np.nan_to_num(self.ramp[j]) * dt)
        self.setpoint = np.where(live, np.where(np.isnan(self.ramp[j]), target, ramped), self.setpoint)
        return BatchCommand(self.setpoint.copy(), target, np.where(live, j, -1), live)

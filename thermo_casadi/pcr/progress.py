"""A one-line progress display for runs on a terminal: cycle k/N, step, temperature, time left."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from ..runtime.loop import Sample
from .program import Program
from .sequencer import ProgramSequencer


class ProgressLine:
    """Redraws one status line at most every ``interval_s`` of wall time.

    Parameters
    ----------
    program, sequencer
        What is running (for the step list and the hold timer).
    stream
        Where to draw (default ``sys.stderr``); nothing is drawn if it is not a terminal
        unless ``force`` is set.
    """

    def __init__(
        self,
        program: Program,
        sequencer: ProgramSequencer,
        stream: TextIO | None = None,
        interval_s: float = 0.25,
        force: bool = False,
    ) -> None:
        self.program = program
        self.sequencer = sequencer
        self.stream = stream or sys.stderr
        self.enabled = force or self.stream.isatty()
        self.interval_s = interval_s
        self._last = 0.0
        self._steps = program.flatten()

    def time_left_s(self, index: int) -> float:
        """Holds still to come after step ``index`` plus the running hold's remainder."""
        remaining = self.sequencer.hold_remaining_s()
        step = self._steps[min(index, len(self._steps) - 1)]
        current = step.hold_s if remaining is None and not step.final_hold else (remaining or 0.0)
        return current + sum(s.hold_s for s in self._steps[index + 1 :] if not s.final_hold)

    def __call__(self, sample: Sample) -> None:
        """``on_sample`` callback."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self.interval_s:
            return
        self._last = now
        cmd = sample.command
        step = self._steps[min(cmd.step, len(self._steps) - 1)]
        cyc = f"cycle {step.cycle}/{step.cycles} " if step.cycles > 1 else ""
        left = self.time_left_s(cmd.step)
        line = (
            f"\r{cyc}{step.stage_name}: {step.name} | {sample.temperature_c:6.2f} C -> "
            f"{cmd.setpoint_c:5.1f} C | {sample.output.voltage_v:4.2f} V | t {sample.t_s:7.1f} s | "
            f"~{left:5.0f} s left "
        )
        self.stream.write(line)
        self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

"""Progress of a run: cycle k/N, step, temperature, time left.

On a terminal one line is redrawn in place; otherwise (nohup, CI, a pipe) a
plain line is printed every :data:`PLAIN_INTERVAL_S`, so a long run is not silent.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from ..runtime.loop import Sample
from .program import Program
from .sequencer import ProgramSequencer

#: Seconds between the plain lines written when the stream is not a terminal.
PLAIN_INTERVAL_S = 5.0


class ProgressLine:
    """Redraws one status line at most every ``interval_s`` of wall time (a line every 5 s off a terminal).

    Parameters
    ----------
    program, sequencer
        What is running (for the step list and the hold timer).
    stream
        Where to draw (default ``sys.stderr``). Not a terminal: a plain line
        every ``plain_interval_s`` (the first one that long after the start), unless
        ``force`` (redraw as on a terminal).
    interval_s
        Redraw interval on a terminal.
    force
        Draw as on a terminal whatever the stream is.
    plain_interval_s
        Interval of the plain lines; ``None`` draws nothing off a terminal.
    input_unit
        The unit of the board's input (``Channels.input.unit``: ``V`` on the DAQ board, ``%`` on a TCLab).
    """

    def __init__(
        self,
        program: Program,
        sequencer: ProgramSequencer,
        stream: TextIO | None = None,
        interval_s: float = 0.25,
        force: bool = False,
        plain_interval_s: float | None = PLAIN_INTERVAL_S,
        input_unit: str = "V",
    ) -> None:
        self.program = program
        self.input_unit = input_unit
        self.sequencer = sequencer
        self.stream = stream or sys.stderr
        self.redraw = force or _isatty(self.stream)
        self.enabled = self.redraw or plain_interval_s is not None
        self.interval_s = interval_s if self.redraw else float(plain_interval_s or 0.0)
        self._last = 0.0 if self.redraw else time.monotonic()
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
        u = _input(sample.output.voltage_v, self.input_unit)
        line = (
            f"{cyc}{step.stage_name}: {step.name} | {sample.temperature_c:6.2f} C -> "
            f"{cmd.setpoint_c:5.1f} C | {u} | t {sample.t_s:7.1f} s | "
            f"~{left:5.0f} s left "
        )
        self.stream.write(f"\r{line}" if self.redraw else f"{line.rstrip()}\n")
        self.stream.flush()

    def close(self) -> None:
        """End the redrawn line (plain lines are ended already)."""
        if self.redraw:
            self.stream.write("\n")
            self.stream.flush()


def _input(value: float, unit: str) -> str:
    """The input as the line shows it: ``1.23 V`` (the DAQ board's, as always), ``45.0 %``."""
    return f"{value:4.2f} V" if unit == "V" else f"{value:5.1f} {unit}"


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or minimal stream
        return False

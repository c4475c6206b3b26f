"""Turns a PCR program into a set point per sample, with the hold-start rule.

For each step the set point goes to the step's temperature (at once, or
ramped at ``ramp_c_per_s``). The hold timer starts only when the ramp is
done *and* the measured temperature is inside ``+-hold_band_c`` of the
target — not when the set point changes, and not during an overshoot outside
the band. A pause holds the previous temperature until :meth:`resume` is
called (from another thread: a terminal, the GUI) or its ``resume_after_s``
has passed. The last step with ``hold_s: 0`` holds until stopped, or for
``final_hold_s`` if given.

The step list can be edited while running (the GUI does): :meth:`set_steps`
replaces the steps after the current one, :meth:`jump_to` moves to any step.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..interfaces import Preview
from ..runtime.loop import SetpointCommand
from .program import FlatStep, Program

EventSink = Callable[..., Any]
#: A ramp is done when the set point is this close to the target.
RAMP_DONE_TOL_C = 1e-9


def ramp_toward(setpoint: Any, target: Any, max_move: Any) -> Any:
    """The ramped set point one sample on: ``target`` if within ``max_move``, else ``max_move`` closer.

    Numbers or arrays (the batch simulation runs many sequencers at once with this rule).
    """
    delta = target - setpoint
    if np.ndim(delta) == 0:
        return target if abs(delta) <= max_move else setpoint + max_move * (1 if delta > 0 else -1)
    return np.where(np.abs(delta) <= max_move, target, setpoint + max_move * np.where(delta > 0, 1.0, -1.0))


def hold_may_start(setpoint: Any, target: Any, temperature: Any, band: float) -> Any:
    """The hold-start rule: the ramp is done *and* the measured temperature is inside ``+-band``.

    Parameters
    ----------
    setpoint, target, temperature
        Set point, step target and measured temperature in C (numbers or arrays).
    band
        Hold band in C.

    Returns
    -------
    bool or numpy.ndarray
    """
    ramp_done = abs(setpoint - target) < RAMP_DONE_TOL_C
    inside = abs(temperature - target) <= band
    return (ramp_done and inside) if np.ndim(ramp_done) == 0 else (ramp_done & inside)


class ProgramSequencer:
    """Set point source for :class:`~thermo_casadi.runtime.loop.ControlLoop`.

    Parameters
    ----------
    steps
        A :class:`Program` or an already flattened step list.
    hold_band_c
        Hold-start band (default: the program's).
    final_hold_s
        How long to hold the final ``hold_s: 0`` step; ``None`` holds until stopped.
    on_event
        Called as ``on_event(kind, t_s, **fields)`` for ``step``, ``hold_start``,
        ``pause``, ``resume`` and ``done``.
    auto_resume
        Leave pause steps at once (when nobody is there to resume them).
    """

    def __init__(
        self,
        steps: Program | Sequence[FlatStep],
        *,
        hold_band_c: float | None = None,
        final_hold_s: float | None = None,
        on_event: EventSink | None = None,
        auto_resume: bool = False,
    ) -> None:
        if isinstance(steps, Program):
            band = steps.hold_band_c if hold_band_c is None else hold_band_c
            flat = steps.flatten()
        else:
            band = 0.5 if hold_band_c is None else hold_band_c
            flat = list(steps)
        if not flat:
            raise ValueError("a schedule needs at least one step")
        self.band = band
        self.final_hold_s = final_hold_s
        self._steps: list[FlatStep] = flat
        self._on_event = on_event or (lambda *a, **k: None)
        self.auto_resume = auto_resume
        self._lock = threading.Lock()
        self._index = 0
        self._entered = False  # step started (set point initialised)
        self._setpoint: float | None = None
        self._hold_start: float | None = None
        self._step_start = 0.0
        self._last_t = 0.0
        self._resume = threading.Event()
        self._jump: int | None = None
        self._frozen = False
        self.finished = False

    # -- control from other threads -------------------------------------------
    @property
    def steps(self) -> list[FlatStep]:
        """A copy of the current step list."""
        with self._lock:
            return list(self._steps)

    @property
    def index(self) -> int:
        """Index of the running step."""
        return self._index

    def attach_events(self, sink: EventSink) -> None:
        """Send events to ``sink`` from now on (the runner's event log)."""
        self._on_event = sink

    def resume(self) -> None:
        """Leave a pause step, or end a :meth:`freeze` (thread-safe)."""
        self._frozen = False
        self._resume.set()

    def freeze(self) -> None:
        """Pause the schedule where it is: hold the set point and stop the hold timer."""
        self._frozen = True

    @property
    def frozen(self) -> bool:
        """Whether :meth:`freeze` is in force."""
        return self._frozen

    def jump_to(self, index: int) -> None:
        """Go to step ``index`` at the next sample (thread-safe)."""
        with self._lock:
            if not 0 <= index < len(self._steps):
                raise IndexError(f"step {index} does not exist; the schedule has {len(self._steps)} steps")
            self._jump = index

    def set_steps(self, future: Sequence[FlatStep]) -> None:
        """Replace every step after the running one (thread-safe).

        A running "hold until stopped" step with new steps after it becomes
        an ordinary zero-length hold: the schedule goes on to them.
        """
        with self._lock:
            head = self._steps[: self._index + 1]
            tail = [replace(s, index=len(head) + i) for i, s in enumerate(future)]
            if tail and head and head[-1].final_hold:
                head[-1] = replace(head[-1], final_hold=False)
            self._steps = head + tail

    def hold_remaining_s(self) -> float | None:
        """Seconds left in the running hold (``None`` before it starts or if infinite)."""
        step = self._steps[self._index]
        if self._hold_start is None or (step.final_hold and self.final_hold_s is None):
            return None
        hold = self.final_hold_s if step.final_hold else step.hold_s
        return max(0.0, hold - (self._last_t - self._hold_start))

    def preview(self, n_samples: int, dt_s: float) -> list[float]:
        """Expected targets for the next ``n_samples`` samples (a predictive controller's view).

        Assumes the running hold lasts its remaining time (a hold that has not
        started yet is assumed to start now) and each later step holds its
        ``hold_s`` from the sample it begins; a pause or a final hold lasts
        beyond the horizon.
        """
        with self._lock:
            out: list[float] = []
            i = self._index
            if i >= len(self._steps):
                return out
            step = self._steps[i]
            started = self._hold_start is not None
            remaining = self._hold_of(step)
            if started and not math.isinf(remaining):
                remaining = max(0.0, remaining - (self._last_t - self._hold_start))
            while len(out) < n_samples:
                # a hold of h seconds ends at the first sample with t - start >= h: ceil(h / dt) samples
                whole = n_samples - len(out)
                count = whole if math.isinf(remaining) else max(1, math.ceil(remaining / dt_s - 1e-9))
                out.extend([step.temperature_c] * min(count, n_samples - len(out)))
                i += 1
                if i >= len(self._steps):
                    out.extend([step.temperature_c] * (n_samples - len(out)))
                    break
                step = self._steps[i]
                remaining = self._hold_of(step)
            return out

    def _hold_of(self, step: FlatStep) -> float:
        """Planned hold of a step in s (infinite for pauses and an unlimited final hold)."""
        if step.pause is not None:
            return math.inf
        if step.final_hold:
            return math.inf if self.final_hold_s is None else self.final_hold_s
        return step.hold_s

    # -- the schedule protocol ---------------------------------------------------
    def update(self, t_s: float, temperature_c: float) -> SetpointCommand | None:
        """Set point for the sample at ``t_s``; ``None`` when the program is done."""
        with self._lock:
            if self._jump is not None:
                self._index, self._jump, self._entered = self._jump, None, False
            dt = t_s - self._last_t if self._entered else 0.0
            self._last_t = t_s
            if self._frozen and self._entered and self._index < len(self._steps):
                if self._hold_start is not None:
                    self._hold_start += dt  # the hold timer stands still
                step = self._steps[self._index]
                return self._command(step)
            while True:
                if self._index >= len(self._steps):
                    if not self.finished:
                        self.finished = True
                        self._on_event("done", t_s)
                    return None
                step = self._steps[self._index]
                if not self._entered:
                    self._enter(step, t_s, temperature_c)
                if self._step_done(step, t_s, temperature_c):
                    self._index += 1
                    self._entered = False
                    continue
                break
            self._advance_setpoint(step, dt)
            return self._command(step)

    def _command(self, step: FlatStep) -> SetpointCommand:
        return SetpointCommand(
            setpoint_c=float(self._setpoint),
            target_c=step.temperature_c,
            stage=step.stage_index,
            cycle=step.cycle,
            step=step.index,
            step_name=step.name,
        )

    def _enter(self, step: FlatStep, t_s: float, temperature_c: float) -> None:
        self._entered = True
        self._step_start = t_s
        self._hold_start = None
        self._resume.clear()
        if self._setpoint is None:
            # start ramps from where the chip is
            self._setpoint = temperature_c if step.ramp_c_per_s is not None else step.temperature_c
        self._on_event("step", t_s, step=step.index, name=step.label, target_c=step.temperature_c)
        if step.pause is not None:
            self._on_event("pause", t_s, step=step.index, message=step.pause.message)

    def _advance_setpoint(self, step: FlatStep, dt: float) -> None:
        target = step.temperature_c
        if step.ramp_c_per_s is None or self._setpoint is None:
            self._setpoint = target
            return
        self._setpoint = ramp_toward(self._setpoint, target, step.ramp_c_per_s * dt)

    def _step_done(self, step: FlatStep, t_s: float, temperature_c: float) -> bool:
        if step.pause is not None:
            after = step.pause.resume_after_s
            timed_out = after is not None and t_s - self._step_start >= after
            if self._resume.is_set() or timed_out or self.auto_resume:
                self._on_event("resume", t_s, step=step.index)
                return True
            return False
        if self._hold_start is None:
            if self._setpoint is not None and hold_may_start(
                self._setpoint, step.temperature_c, temperature_c, self.band
            ):
                self._hold_start = t_s
                self._on_event("hold_start", t_s, step=step.index, temperature_c=temperature_c)
            else:
                return False
        if step.final_hold:
            return self.final_hold_s is not None and t_s - self._hold_start >= self.final_hold_s
        return t_s - self._hold_start >= step.hold_s


def sequencer_preview(sequencer: ProgramSequencer, dt_s: float) -> Preview:
    """The program's coming targets as a controller's preview (``preview(n) -> n targets``).

    Parameters
    ----------
    sequencer
        The sequencer the run follows (a live edit shows up in the next preview).
    dt_s
        The loop's sample time.

    Returns
    -------
    Preview
        See :data:`thermo_casadi.interfaces.Preview`.
    """

    def preview(n: int) -> list[float]:
        return [float(x) for x in sequencer.preview(n, dt_s)]

    return preview

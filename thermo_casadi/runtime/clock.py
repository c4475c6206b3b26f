"""Clocks for the control loop: the wall clock, and a simulated one for lock-step runs.

The loop never calls ``time`` directly: it asks a :class:`Clock`, so tests and
lock-step runs on the simulated board never sleep, and real-time runs keep
their deadlines on the monotonic clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """What the loop needs of a clock."""

    def now(self) -> float:
        """Current time in seconds (any origin, monotonic)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at time ``t`` (immediately if it has passed)."""
        ...


class MonotonicClock:
    """``time.monotonic`` with a sleep that wakes within ~0.1 ms of the deadline.

    ``time.sleep`` alone overshoots by up to a scheduler tick; sleeping until
    ``spin_s`` before the deadline and then spinning keeps the jitter of a
    55 ms loop well under a millisecond at the cost of a little CPU.

    Parameters
    ----------
    spin_s
        Spin (instead of sleeping) for this long before each deadline.
    idle
        Housekeeping run at the start of a wait when at least ``idle_margin_s``
        are left (the real-time section's garbage collection), so it never
        falls inside a sample.
    idle_margin_s
        Slack needed before ``idle`` runs.
    """

    def __init__(
        self, spin_s: float = 0.0015, idle: Callable[[], None] | None = None, idle_margin_s: float = 0.01
    ) -> None:
        self.spin_s = spin_s
        self.idle = idle
        self.idle_margin_s = idle_margin_s

    def now(self) -> float:
        """Seconds on the monotonic clock."""
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        """Housekeeping if there is time, sleep, then spin for the last ``spin_s`` seconds."""
        if self.idle is not None and t - time.monotonic() > self.idle_margin_s:
            self.idle()
        remaining = t - time.monotonic()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.monotonic() < t:
            pass


class SimulatedClock:
    """A clock that jumps to each deadline: lock-step runs and tests never wait."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)

    def now(self) -> float:
        """The simulated time."""
        return self._t

    def sleep_until(self, t: float) -> None:
        """Advance to ``t`` at once (never backwards)."""
        self._t = max(self._t, float(t))

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass (e.g. to simulate a slow sample in a test)."""
        self._t += float(dt)

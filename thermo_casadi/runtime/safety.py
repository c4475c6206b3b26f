"""Host-side safety interlocks, independent of the controller.

The monitor sees every sample (temperature, board flags, the voltage that was
applied) and raises :class:`~thermo_casadi.errors.SafetyTrip` with a reason
code when something is wrong. The loop then turns the heater off and the fan
on. Checks:

``over_temperature``
    temperature above ``max_temperature_c`` (default 105 C) for
    ``debounce_samples`` consecutive samples (the board has its own cutoff).
``sensor_fault``
    the ADC at a rail (open or shorted sensor), a NaN/inf temperature, or a
    physically impossible rate of change (``max_rate_c_per_s``).
``cannot_control``
    the heater at >= ``near_max_fraction`` of its maximum for
    ``runaway_window_s`` while the chip stays more than ``min_rise_c`` below
    the set point and rises less than ``min_rise_c`` (heater detached, supply
    dead) — a heater near its maximum *at* the set point is normal while the
    slow mode charges; or the temperature rising by more than ``min_rise_c``
    over that window while the heater is off (heater stuck on).
``board_fault``
    the board reports its own over-temperature latch, a watchdog trip, or
    a reset (sequence number jump).
``lost_board``
    raised by the loop when the board stops answering after retries.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

from ..board.driver import Reading
from ..config import ConfigReader
from ..deprecation import renamed_fields
from ..errors import SafetyTrip

#: The highest host trip limit accepted (C): above it the film and its bonding are at risk, and the
#: default calibration no longer reads (its ADC range ends near 162 C).
MAX_HOST_LIMIT_C = 160.0
#: The host trip limit when nothing sets one (C).
DEFAULT_MAX_TEMPERATURE_C = 105.0

SAFETY_KEYS = (
    "max_temperature_c",
    "max_rate_c_per_s",
    "debounce_samples",
    "runaway_window_s",
    "min_rise_c",
    "near_max_fraction",
)


@dataclass(frozen=True)
class SafetyLimits:
    """Thresholds of the host interlocks (see the module docstring).

    Attributes
    ----------
    max_temperature_c
        Host over-temperature limit in C.
    max_rate_c_per_s
        Largest believable rate of change; faster means a sensor fault.
    debounce_samples
        Consecutive samples over the temperature limit before a trip.
    runaway_window_s
        Window of the "cannot control" checks, in s.
    min_rise_c
        Rise expected (heater at maximum) or not expected (heater off) over the window.
    near_max_fraction
        Heater voltage counted as "at maximum", as a fraction of ``v_max_v``.
    """

    max_temperature_c: float = DEFAULT_MAX_TEMPERATURE_C
    max_rate_c_per_s: float = 300.0
    debounce_samples: int = 2
    runaway_window_s: float = 2.0
    min_rise_c: float = 2.0
    near_max_fraction: float = 0.9

    def replace(self, **changes: Any) -> SafetyLimits:
        """A copy with ``changes`` (e.g. ``max_temperature_c`` from ``run --max-c``)."""
        return replace(self, **changes)

    @classmethod
    def from_reader(cls, reader: ConfigReader, *, check_keys: bool = True) -> SafetyLimits:
        """Read limits from a mapping of :data:`SAFETY_KEYS` (all optional).

        ``check_keys=False`` when the mapping also holds other keys (a
        program's ``limits:`` has ``min_c`` and ``max_c`` too) checked by the caller.
        """
        if check_keys:
            reader.check_keys(SAFETY_KEYS)
        d = cls()
        return cls(
            max_temperature_c=reader.number(
                "max_temperature_c",
                d.max_temperature_c,
                minimum=0,
                maximum=MAX_HOST_LIMIT_C,
                exclusive_minimum=True,
            ),
            max_rate_c_per_s=reader.number(
                "max_rate_c_per_s", d.max_rate_c_per_s, minimum=0, exclusive_minimum=True
            ),
            debounce_samples=reader.integer("debounce_samples", d.debounce_samples, minimum=1),
            runaway_window_s=reader.number(
                "runaway_window_s", d.runaway_window_s, minimum=0, exclusive_minimum=True
            ),
            min_rise_c=reader.number("min_rise_c", d.min_rise_c, minimum=0),
            near_max_fraction=reader.number("near_max_fraction", d.near_max_fraction, minimum=0, maximum=1),
        )


@renamed_fields({"v_max": "v_max_v"})
class SafetyMonitor:
    """Checks every sample; raises :class:`SafetyTrip` when an interlock fires.

    Parameters
    ----------
    limits
        Thresholds.
    v_max_v
        The heater's maximum voltage (for "at maximum").
    dt_s
        Sample time.
    """

    def __init__(self, limits: SafetyLimits, v_max_v: float, dt_s: float) -> None:
        self.limits = limits
        self.v_max_v = v_max_v
        self.dt_s = dt_s
        self._window = max(2, round(limits.runaway_window_s / dt_s))
        self._history: deque[tuple[float, float, float]] = deque(maxlen=self._window + 1)
        self._over = 0
        self._last: float | None = None
        self._last_board_s: float | None = None

    def check(
        self,
        temperature_c: float,
        applied_v: float,
        reading: Reading | None = None,
        setpoint_c: float = math.inf,
    ) -> None:
        """Check one sample.

        Parameters
        ----------
        temperature_c
            The measured temperature (NaN when the board reports a sensor fault).
        applied_v
            Heater voltage held over the sample that ended with this reading.
        setpoint_c
            The set point in force (``inf`` if unknown: the chip always "wants heat").
        reading
            The board's reading, whose flags (``sensor_open``, ``sensor_short``,
            ``over_temperature_latched``, ``watchdog_tripped``, ``reset_detected``)
            are checked; ``None`` when there is no board (a model run).

        Raises
        ------
        SafetyTrip
            With ``reason`` one of ``sensor_fault``, ``board_fault``,
            ``over_temperature``, ``cannot_control``.
        """
        lim = self.limits
        if reading is not None:
            if reading.sensor_open:
                raise SafetyTrip("sensor_fault", "sensor open: ADC at its upper rail")
            if reading.sensor_short:
                raise SafetyTrip("sensor_fault", "sensor shorted: ADC at its lower rail")
            if reading.over_temperature_latched:
                raise SafetyTrip("board_fault", "the board's own over-temperature cutoff has latched")
            if reading.watchdog_tripped:
                raise SafetyTrip("board_fault", "the board's watchdog switched the heater off")
            if reading.reset_detected:
                raise SafetyTrip("board_fault", "the board was reset (sequence number jumped)")
        if not math.isfinite(temperature_c):
            raise SafetyTrip("sensor_fault", f"temperature reading is {temperature_c}")
        self._over = self._over + 1 if temperature_c > lim.max_temperature_c else 0
        if self._over >= lim.debounce_samples:
            raise SafetyTrip(
                "over_temperature",
                f"{temperature_c:.2f} C > {lim.max_temperature_c:g} C for {self._over} samples",
            )
        board_s = reading.board_time_s if reading is not None else None
        if self._last is not None:
            # no debounce here: noise never moves 300 C/s, a jump that large is a fault even once.
            # Over the board's own elapsed time when it is longer than a sample: a host stall of
            # 0.4 s while heating is a real 0.4 s of heating, not a 300 C/s jump.
            elapsed_s = self.dt_s
            if board_s is not None and self._last_board_s is not None:
                elapsed_s = max(self.dt_s, board_s - self._last_board_s)
            rate = (temperature_c - self._last) / elapsed_s
            if abs(rate) > lim.max_rate_c_per_s:
                raise SafetyTrip(
                    "sensor_fault",
                    f"temperature changes at {rate:.0f} C/s, faster than the chip can "
                    f"({lim.max_rate_c_per_s:g} C/s)",
                )
        self._last = temperature_c
        self._last_board_s = board_s
        self._history.append((temperature_c, applied_v, setpoint_c))
        if len(self._history) > self._window:
            self._check_runaway()

    def _check_runaway(self) -> None:
        lim = self.limits
        temps = [h[0] for h in self._history]
        volts = [h[1] for h in list(self._history)[:-1]]  # voltages that acted on this window
        wants_heat = all(sp - t > lim.min_rise_c for t, _, sp in self._history)
        rise = temps[-1] - temps[0]
        window = self._window * self.dt_s
        at_max = all(v >= lim.near_max_fraction * self.v_max_v for v in volts)
        if at_max and wants_heat and rise < lim.min_rise_c:
            raise SafetyTrip(
                "cannot_control",
                f"heater at maximum for {window:.2f} s but the temperature rose only {rise:.2f} C "
                "(heater detached or supply failed?)",
            )
        if all(v <= 0.0 for v in volts) and rise > lim.min_rise_c:
            raise SafetyTrip(
                "cannot_control",
                f"temperature rose {rise:.2f} C in {window:.2f} s with the heater off (heater stuck on?)",
            )

    def reset(self) -> None:
        """Forget history (after a deliberate pause or a board reconnect)."""
        self._history.clear()
        self._over = 0
        self._last = None
        self._last_board_s = None

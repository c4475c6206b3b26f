"""The deadline-driven control loop: board, controller, safety, schedule, log.

One sample ``k`` (due at ``t0 + k dt`` on the loop's clock, so timing never
drifts):

1. one "set DAC then read ADC" exchange with the board: it applies the
   voltage computed at sample ``k - 1`` and returns the temperature ``y_k``
   measured as that voltage starts to act (one round trip per sample, so the
   controller's output reaches the heater one sample after its measurement:
   the ``default`` controller compensates that delay);
2. the host interlocks check the reading (:mod:`.safety`);
3. the schedule gives the set point for this sample (PCR sequencer, GUI);
4. the controller computes the voltage for the next exchange;
5. one row is logged: ``t_s = k dt``, the temperature, the voltage the board
   applies from ``t_k`` (``voltage_v``, quantised, as a dataset wants it) and
   the new command (``command_v``).

In lock-step the simulated board advances one sample per exchange and the
loop runs as fast as the board answers; in real time it waits for each
deadline on the monotonic clock.

Whatever ends the loop — the schedule finishing, a stop request, a safety
trip, a lost board, Ctrl-C or a bug — the heater is switched off, the fan on
after a trip, and the log is flushed before :meth:`ControlLoop.run` returns
or re-raises.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from ..board.driver import NO_CODE, Reading
from ..errors import BoardError, SafetyTrip
from ..interfaces import Controller, ControlOutput
from .clock import Clock
from .logger import CsvLog, EventLog
from .safety import SafetyMonitor

FanPolicy = Literal["always_on", "cooling", "off"]
FAN_POLICIES: tuple[str, ...] = ("always_on", "cooling", "off")

LOG_COLUMNS = (
    "t_s",
    "setpoint_c",
    "target_c",
    "temperature_c",
    "voltage_v",
    "command_v",
    "q",
    "integral",
    "saturated",
    "adc_code",
    "dac_code",
    "fan",
    "stage",
    "cycle",
    "step",
    "step_name",
    "flags",
    "late_ms",
)


class BoardLike(Protocol):
    """What the loop needs of a board driver."""

    def exchange(self, voltage_v: float) -> Reading:
        """Set the heater voltage and read one sample."""
        ...

    def heater_off(self) -> None:
        """Switch the heater off."""
        ...

    def set_fan(self, on: bool) -> None:
        """Switch the fan."""
        ...


#: The loop's controller Protocol (an old name of :class:`~thermo_casadi.interfaces.Controller`).
ControllerLike = Controller


@dataclass(frozen=True)
class SetpointCommand:
    """What the schedule wants at one sample."""

    setpoint_c: float
    target_c: float
    stage: int = 0
    cycle: int = 0
    step: int = 0
    step_name: str = ""


class ScheduleLike(Protocol):
    """Gives the set point per sample; ``None`` ends the run."""

    def update(self, t_s: float, temperature_c: float) -> SetpointCommand | None:
        """The command for the sample at ``t_s`` with measured ``temperature_c``."""
        ...


@dataclass(frozen=True)
class Sample:
    """One logged sample, also handed to ``on_sample`` callbacks (GUI, progress)."""

    k: int
    t_s: float
    command: SetpointCommand
    temperature_c: float
    output: ControlOutput
    fan: bool
    reading: Reading


def fan_wanted(policy: str, setpoint_c: Any, temperature_c: Any) -> Any:
    """The fan a policy asks for: ``always_on``, ``off``, or ``cooling`` (set point 0.5 C below the chip).

    Numbers or arrays (the batch simulation applies the policy to many chips at once).
    """
    if policy == "always_on":
        return True if np.ndim(temperature_c) == 0 else np.ones(np.shape(temperature_c), dtype=bool)
    if policy == "off":
        return False if np.ndim(temperature_c) == 0 else np.zeros(np.shape(temperature_c), dtype=bool)
    return setpoint_c < temperature_c - 0.5


@dataclass(frozen=True)
class LoopResult:
    """How a run ended, and its timing statistics.

    Attributes
    ----------
    status
        ``completed`` (schedule finished), ``stopped`` (stop requested),
        ``tripped`` (a safety interlock or a lost board), ``interrupted`` (Ctrl-C).
    trip_reason, trip_detail
        Reason code and text of a trip (see :mod:`.safety`), else ``None``.
    samples
        Rows logged.
    timing
        Wake-up lateness and per-sample overhead statistics, overruns, wall time.
    """

    status: str
    trip_reason: str | None
    trip_detail: str | None
    samples: int
    timing: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the run ended as planned (completed or stopped on request)."""
        return self.status in ("completed", "stopped")


def _percentiles(values: list[float], scale: float) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    arr = np.asarray(values) * scale
    return {
        "p50": float(np.percentile(arr, 50)),
        "p99": float(np.percentile(arr, 99)),
        "max": float(arr.max()),
    }


class ControlLoop:
    """Runs a schedule on a board with a controller, safely.

    Parameters
    ----------
    board
        Board driver (real or simulated); see :class:`BoardLike`.
    controller
        See :class:`~thermo_casadi.interfaces.Controller`.
    safety
        Host interlocks.
    clock
        :class:`~.clock.MonotonicClock` for real time, :class:`~.clock.SimulatedClock`
        for lock-step runs and tests.
    dt_s
        Sample time.
    realtime
        Wait for each deadline and send the new voltage at once (``True``), or
        run lock-step as fast as the board answers (``False``).
    fan_policy
        ``always_on``, ``cooling`` (on while the set point is below the
        temperature) or ``off``.
    """

    def __init__(
        self,
        board: BoardLike,
        controller: Controller,
        safety: SafetyMonitor,
        clock: Clock,
        *,
        dt_s: float,
        realtime: bool,
        fan_policy: FanPolicy = "always_on",
        retries: Callable[[], int] | None = None,
    ) -> None:
        if fan_policy not in FAN_POLICIES:
            raise ValueError(f"fan_policy = {fan_policy!r}: expected one of {', '.join(FAN_POLICIES)}")
        self.board = board
        self.controller = controller
        self.safety = safety
        self.clock = clock
        self.dt_s = dt_s
        self.realtime = realtime
        self.fan_policy = fan_policy
        self._retries = retries or (lambda: 0)
        self.stop_event = threading.Event()
        #: Set from another thread (the GUI's fan switch) to force the fan on or off.
        self.fan_override: bool | None = None
        #: Live figures for a status line (read from other threads; updated every sample).
        self.live: dict[str, float] = {"samples": 0, "overruns": 0, "late_ms": 0.0, "worst_late_ms": 0.0}

    def request_stop(self) -> None:
        """Ask the loop to stop at the next sample (thread-safe)."""
        self.stop_event.set()

    def _fan_for(self, command: SetpointCommand, temperature_c: float) -> bool:
        if self.fan_override is not None:
            return self.fan_override
        return fan_wanted(self.fan_policy, command.setpoint_c, temperature_c)

    def run(
        self,
        schedule: ScheduleLike,
        log: CsvLog,
        events: EventLog,
        on_sample: Callable[[Sample], None] | None = None,
    ) -> LoopResult:
        """Run until the schedule ends, a stop is requested, or something trips.

        The CSV ``log`` must have :data:`LOG_COLUMNS`. ``log`` and ``events``
        are flushed (not closed) before returning.
        """
        status, reason, detail = "completed", None, None
        lateness: list[float] = []
        overhead: list[float] = []
        overruns = 0
        k = 0
        v = 0.0
        fan: bool | None = None
        setpoint = math.inf  # until the schedule has spoken, assume the chip wants heat
        wall0 = time.perf_counter()
        t_s = 0.0
        try:
            reading = self.board.exchange(0.0)
            t0 = self.clock.now()
            events.log("start", 0.0, realtime=self.realtime, dt_s=self.dt_s, fan_policy=self.fan_policy)
            started = False
            while True:
                t_s = k * self.dt_s
                late = 0.0
                if k > 0:
                    deadline = t0 + t_s
                    if self.realtime:
                        self.clock.sleep_until(deadline)
                        late = self.clock.now() - deadline
                        lateness.append(late)
                        if late > 0.5 * self.dt_s:
                            overruns += 1
                            # late start: this sample runs now, and the grid restarts from it, so the
                            # next one is a period later instead of bunched after it (a controller
                            # tuned for dt would see two samples ~0 s apart); t_s goes on counting samples
                            t0 += late
                            events.log("overrun", t_s, late_ms=late * 1e3, grid_shift_ms=late * 1e3)
                    else:
                        self.clock.sleep_until(deadline)
                    reading = self.board.exchange(v)
                work0 = time.perf_counter()
                temperature = float(reading.temperature_c)
                self.safety.check(temperature, v, reading, setpoint)
                if self.stop_event.is_set():
                    status = "stopped"
                    events.log("stop", t_s, by="request")
                    break
                command = schedule.update(t_s, temperature)
                if command is None:
                    break
                setpoint = command.setpoint_c
                if not started:
                    self.controller.reset(temperature, command.setpoint_c)
                    started = True
                out = self.controller.step(command.setpoint_c, temperature)
                v = float(out.voltage_v)
                want_fan = self._fan_for(command, temperature)
                if want_fan != fan:
                    self.board.set_fan(want_fan)
                    fan = want_fan
                log.write(
                    (
                        t_s,
                        command.setpoint_c,
                        command.target_c,
                        temperature,
                        reading.voltage_v,  # applied from t_k on
                        v,  # the command, applied from the next exchange on
                        out.q,
                        out.integral,
                        out.saturated,
                        None if reading.adc_code == NO_CODE else reading.adc_code,
                        None if reading.dac_code == NO_CODE else reading.dac_code,
                        fan,
                        command.stage,
                        command.cycle,
                        command.step,
                        command.step_name,
                        int(reading.status),
                        late * 1e3,
                    )
                )
                overhead.append(time.perf_counter() - work0)
                self.live = {
                    "samples": k + 1,
                    "overruns": overruns,
                    "late_ms": late * 1e3,
                    "worst_late_ms": max(self.live["worst_late_ms"], late * 1e3),
                }
                if on_sample is not None:
                    on_sample(Sample(k, t_s, command, temperature, out, fan, reading))
                k += 1
        except SafetyTrip as trip:
            status, reason, detail = "tripped", trip.reason, trip.detail
        except BoardError as exc:
            status, reason, detail = "tripped", "lost_board", str(exc)
        except KeyboardInterrupt:
            status = "interrupted"
            events.log("stop", t_s, by="keyboard interrupt")
        finally:
            self._make_safe(status == "tripped", events, t_s)
            if status == "tripped":
                events.log("trip", t_s, reason=reason, detail=detail)
            log.flush()
        timing = {
            "lateness_ms": _percentiles(lateness, 1e3),
            "overhead_us": _percentiles(overhead, 1e6),
            "overruns": overruns,
            "retries": int(self._retries()),
            "wall_s": time.perf_counter() - wall0,
            "simulated_s": k * self.dt_s,
        }
        events.log("end", t_s, status=status, samples=k)
        return LoopResult(status, reason, detail, k, timing)

    def _make_safe(self, tripped: bool, events: EventLog, t_s: float) -> None:
        """Heater off (and fan on after a trip), whatever state the board is in."""
        try:
            self.board.heater_off()
        except Exception as exc:  # the board may be gone; its own watchdog then turns the heater off
            events.log("heater_off_failed", t_s, error=str(exc))
        if tripped:
            try:
                self.board.set_fan(True)
            except Exception as exc:
                events.log("fan_on_failed", t_s, error=str(exc))

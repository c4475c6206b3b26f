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

The input columns are named from the board's channels
(:class:`~thermo_casadi.channels.Channels`, :func:`log_columns`): the DAQ
board's are ``voltage_v`` and ``command_v``, a TCLab's ``heater1_pct`` and
``command_pct``, followed by its further logged channels (``heater2_pct``,
``t2_c``); the controller's output is in the input's unit. A board whose own
host limits trip raises :class:`~thermo_casadi.errors.SafetyTrip` with the
reading that tripped, logged as the ``trip`` row like an interlock's.

The log holds every sample the loop received: a reading that trips an
interlock is logged too (``record = trip``, its NaN temperature and flags),
so is the one received when the schedule ends or a stop comes (``record =
end``), and every run ends with one row holding the board's answer to the heater-off
(``record = heater_off``, the applied ``dac_code``, normally 0) or, when the
board did not answer, ``record = heater_off_unconfirmed``. The ``start`` event
is written before the first exchange.

In lock-step the simulated board advances one sample per exchange and the
loop runs as fast as the board answers; in real time it waits for each
deadline on the monotonic clock.

Whatever ends the loop — the schedule finishing, a stop request, a safety
trip, a lost board, Ctrl-C or a bug — the heater is switched off, the fan on
after a trip, and the log is flushed before :meth:`ControlLoop.run` returns
or re-raises.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from ..board.driver import NO_CODE, Reading
from ..channels import Channels, channels_of
from ..errors import BoardError, BoardTimeout, SafetyTrip
from ..interfaces import Controller, ControlOutput
from .clock import Clock
from .logger import CsvLog, EventLog, LogWriteError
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
    "record",
)


def log_columns(channels: Channels) -> tuple[str, ...]:
    """The loop's log columns for a board with ``channels``.

    :data:`LOG_COLUMNS` with the input columns named from the channels (the
    DAQ board's are ``voltage_v`` and ``command_v``: its logs are unchanged)
    and the further logged channels after ``command_*``.
    """
    named = {"voltage_v": channels.input_column, "command_v": channels.command_column}
    out: list[str] = []
    for col in LOG_COLUMNS:
        out.append(named.get(col, col))
        if col == "command_v":
            out.extend(channels.logged_columns)
    return tuple(out)


#: ``record`` of a row: empty for a control sample, else what the row records.
END_RECORD = "end"  # the sample received when the schedule ended or a stop came (no control step)
TRIP_RECORD = "trip"  # the sample that tripped an interlock (no control step ran on it)
HEATER_OFF_RECORD = "heater_off"  # the board's answer to the heater-off (``dac_code`` 0)
UNCONFIRMED_RECORD = "heater_off_unconfirmed"  # the board did not confirm the heater-off


class BoardLike(Protocol):
    """What the loop needs of a board driver."""

    def exchange(self, voltage_v: float) -> Reading:
        """Set the heater voltage and read one sample."""
        ...

    def heater_off(self) -> Any:
        """Switch the heater off; returns the DAC code the board applies (if it says)."""
        ...

    # Optional, found with getattr: ``channels`` (a :class:`~thermo_casadi.channels.Channels`;
    # default the DAQ board's) and ``exchange_off()`` (a board with inputs besides the loop's --
    # the TCLab's heater 2 -- switches them all off and reads; default ``exchange(0.0)``).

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
        ``tripped`` (a safety interlock, a lost board or a log that cannot be
        written), ``interrupted`` (Ctrl-C, or a signal through
        :meth:`ControlLoop.request_stop`).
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


def _sample_row(
    t_s: float,
    command: SetpointCommand | None,
    temperature_c: float,
    reading: Reading | None,
    command_v: float,
    out: ControlOutput,
    fan: bool | None,
    late_ms: float,
    record: str = "",
    n_logged: int = 0,
) -> tuple[Any, ...]:
    """One log row in :func:`log_columns` order (:data:`LOG_COLUMNS` when ``n_logged`` is 0).

    ``command`` is ``None`` before the schedule spoke, ``reading`` when the
    board gave none (a heater-off it did not answer); ``n_logged`` further
    channels are taken from ``reading.extra`` (NaN where it has none).
    """
    c = command or SetpointCommand(math.nan, math.nan, step_name="")
    r = reading
    extra = tuple(r.extra) if r is not None else ()
    logged = tuple(extra[i] if i < len(extra) else math.nan for i in range(n_logged))
    return (
        t_s,
        c.setpoint_c,
        c.target_c,
        temperature_c,
        math.nan if r is None else r.voltage_v,  # applied from t_k on
        command_v,  # the command, applied from the next exchange on
        *logged,
        out.q,
        out.integral,
        out.saturated,
        None if r is None or r.adc_code == NO_CODE else r.adc_code,
        None if r is None or r.dac_code == NO_CODE else r.dac_code,
        fan,
        c.stage,
        c.cycle,
        c.step,
        c.step_name,
        0 if r is None else int(r.status),
        late_ms,
        record,
    )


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
        #: Names, units and range of the board's input and output (the DAQ board's by default).
        self.channels = channels_of(board, dt_s=dt_s)
        self.controller = controller
        self.safety = safety
        self.clock = clock
        self.dt_s = dt_s
        self.realtime = realtime
        self.fan_policy = fan_policy
        self._retries = retries or (lambda: 0)
        self.stop_event = threading.Event()
        self._stop_by = ("request", "stopped")
        #: Set from another thread (the GUI's fan switch) to force the fan on or off.
        self.fan_override: bool | None = None
        #: Live figures for a status line (read from other threads; updated every sample).
        self.live: dict[str, float] = {"samples": 0, "overruns": 0, "late_ms": 0.0, "worst_late_ms": 0.0}

    def request_stop(self, by: str = "request", interrupted: bool = False) -> None:
        """Ask the loop to stop at the next sample (thread-safe).

        Parameters
        ----------
        by
            Who asked (``request``, ``SIGTERM`` ...), in the ``stop`` event.
        interrupted
            End as ``interrupted`` (a signal: the run did not end as planned)
            instead of ``stopped`` (a stop the user chose, e.g. the GUI's button).
        """
        if not self.stop_event.is_set():
            self._stop_by = (by, "interrupted" if interrupted else "stopped")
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

        The CSV ``log`` must have :func:`log_columns` of the board's channels. ``log`` and ``events``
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
        command: SetpointCommand | None = None
        next_row_t = 0.0
        late = 0.0
        n_logged = len(self.channels.logged)
        row = functools.partial(_sample_row, n_logged=n_logged)
        t0 = self.clock.now()
        events.log("start", 0.0, realtime=self.realtime, dt_s=self.dt_s, fan_policy=self.fan_policy)
        try:
            reading = self.board.exchange(0.0)
            t0 = self.clock.now()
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
                try:
                    self.safety.check(temperature, v, reading, setpoint)
                except SafetyTrip:
                    # the reading that tripped is data too: log it before the heater-off row
                    log.write(
                        row(t_s, command, temperature, reading, 0.0, _NO_OUTPUT, fan, late * 1e3, TRIP_RECORD)
                    )
                    next_row_t = t_s + self.dt_s
                    raise
                if self.stop_event.is_set():
                    by, status = self._stop_by
                    events.log("stop", t_s, by=by)
                next_command = None if self.stop_event.is_set() else schedule.update(t_s, temperature)
                if next_command is None:  # received, but no control step follows: logged as the end
                    log.write(
                        row(t_s, command, temperature, reading, 0.0, _NO_OUTPUT, fan, late * 1e3, END_RECORD)
                    )
                    next_row_t = t_s + self.dt_s
                    break
                command = next_command
                setpoint = command.setpoint_c
                if not started:
                    self.controller.reset(temperature, command.setpoint_c)
                    started = True
                out = self.controller.step(command.setpoint_c, temperature)
                v = float(out.voltage_v)
                want_fan = self._fan_for(command, temperature) and self.channels.fan
                if want_fan != fan:
                    self.board.set_fan(want_fan)
                    fan = want_fan
                log.write(row(t_s, command, temperature, reading, v, out, fan, late * 1e3))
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
                next_row_t = k * self.dt_s
        except SafetyTrip as trip:
            status, reason, detail = "tripped", trip.reason, trip.detail
            if isinstance(trip.reading, Reading):  # the board's own limits: the sample that tripped
                r = trip.reading
                log.write(
                    row(t_s, command, r.temperature_c, r, 0.0, _NO_OUTPUT, fan, late * 1e3, TRIP_RECORD)
                )
                next_row_t = t_s + self.dt_s
        except BoardError as exc:
            status, reason, detail = "tripped", "lost_board", str(exc)
        except LogWriteError as exc:  # a full disk: nothing more would be recorded, so stop like a trip
            status, reason, detail = "tripped", "log_write_failed", str(exc)
        except KeyboardInterrupt:
            status = "interrupted"
            events.log("stop", t_s, by="keyboard interrupt")
        finally:
            # lock-step: the heater-off exchange is the next sample; real time: now
            t_off = self.clock.now() - t0 if self.realtime else next_row_t
            self._make_safe(status == "tripped", events, t_off, log, command, fan)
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

    def _make_safe(
        self,
        tripped: bool,
        events: EventLog,
        t_s: float,
        log: CsvLog,
        command: SetpointCommand | None,
        fan: bool | None,
    ) -> None:
        """Heater off (and fan on after a trip), whatever state the board is in; log the board's answer.

        The heater-off is a "set DAC 0 then read" exchange, so the final row
        holds the DAC code the board says it applies and a last temperature.
        If that fails (the board is gone: its own watchdog then turns the
        heater off), a plain heater-off is tried; if the board confirms
        neither, the row says ``heater_off_unconfirmed``.
        """
        reading: Reading | None = None
        temperature = math.nan
        silent = False  # the board timed out twice: a fan request would only wait out its retries
        exchange_off = getattr(self.board, "exchange_off", None) or (lambda: self.board.exchange(0.0))
        try:
            reading = exchange_off()
            temperature = float(reading.temperature_c)
        except Exception as exc:
            events.log("heater_off_exchange_failed", t_s, error=str(exc))
            try:  # a plain heater-off, in case only the reading is broken
                code = self.board.heater_off()
                if isinstance(code, int):  # the board's "set DAC" reply: the code, no temperature
                    volts = 0.0 if code == 0 else math.nan
                    reading = dataclasses.replace(Reading.of_model(math.nan, volts), dac_code=code)
            except Exception as exc2:
                events.log("heater_off_failed", t_s, error=str(exc2))
                silent = isinstance(exc, BoardTimeout) and isinstance(exc2, BoardTimeout)
        confirmed = reading is not None and (
            reading.dac_code == 0 or (reading.dac_code == NO_CODE and reading.voltage_v == 0.0)
        )  # a board without codes (a model-backed plant) confirms with the voltage it applies
        if not confirmed:
            events.log("heater_off_unconfirmed", t_s, dac_code=None if reading is None else reading.dac_code)
        if tripped and silent:
            events.log("fan_on_skipped", t_s, error="the board does not answer")
        elif tripped and self.channels.fan:
            try:
                self.board.set_fan(True)
                fan = True
            except Exception as exc:
                events.log("fan_on_failed", t_s, error=str(exc))
        record = HEATER_OFF_RECORD if confirmed else UNCONFIRMED_RECORD
        log.write(
            _sample_row(
                t_s,
                command,
                temperature,
                reading,
                0.0,
                _NO_OUTPUT,
                fan,
                math.nan,
                record,
                len(self.channels.logged),
            )
        )


_NO_OUTPUT = ControlOutput(voltage_v=0.0)

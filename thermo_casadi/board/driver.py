"""Host-side driver of the DAQ board over any pyserial port.

:func:`open_board` opens ``"sim"`` (a simulated board on a pseudo-terminal,
started in this process) or any device or URL pyserial understands
(``/dev/ttyUSB0``, a pty path, ``socket://host:port``, ``loop://``) and
returns a :class:`Board`: a context manager whose every call has a timeout
and a bounded number of retries, and which always switches the heater off
when it closes. Codes become engineering units through a
:class:`~thermo_casadi.board.calibration.Calibration`.

Timing convention of :meth:`Board.exchange`: the board writes the DAC, then
converts the ADC at once, so the reading returned by ``exchange(v_k)`` is
the temperature ``y_k`` at the instant ``v_k`` starts acting (the dataset and
model convention: ``y_k`` is measured before ``v_k`` is applied). A loop with
one exchange per sample therefore computes ``v_{k+1}`` from ``y_k``.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import serial

from ..channels import Channels, daq_channels
from ..config import ConfigReader
from ..errors import BoardError, BoardProtocolError, BoardTimeout, ConfigError
from ..packaged import config_root
from .calibration import Calibration, load_calibration
from .clock import Clock
from .portlock import PortLock
from .protocol import (
    REPLY_TYPES,
    ClearLatch,
    ErrorCode,
    ErrorReply,
    Exchange,
    FrameParser,
    Heartbeat,
    Identify,
    IdentifyReply,
    Message,
    ProtocolError,
    Read,
    Sample,
    SetDac,
    SetFan,
    Status,
    Watchdog,
    encode,
)
from .tclab_ports import is_tclab_device
from .urlhandler import register as _register_url_handlers

_register_url_handlers()  # sim:// (the driver never imports the simulator itself)
#: Device short forms: ``--device sim`` is ``sim://`` (paper model 4, lock-step).
SHORT_FORMS: dict[str, str] = {"sim": "sim://", "fw": "fw://"}

DEFAULT_TIMEOUT_S = 0.2
DEFAULT_RETRIES = 3


def shipped_board_baud() -> int:
    """The line rate of the shipped board file (``configs/boards/at89c2051.yaml``).

    The firmware runs at exactly this rate (57600 at 11.0592 MHz; timer 1
    cannot make 115200 from that crystal), so a real port opened without
    ``baudrate`` talks to the board as built.
    """
    path = config_root() / "boards" / "at89c2051.yaml"
    return ConfigReader.from_file(path).integer("baud", 57600, minimum=300)


#: Line speed of a real serial port when none is given: the board file's (57600).
DEFAULT_BAUDRATE = shipped_board_baud()
#: ``adc_code`` / ``dac_code`` of a reading from a board without converters (:meth:`Reading.of_model`).
NO_CODE = -1


@dataclass(frozen=True)
class BoardInfo:
    """What :meth:`Board.identify` reports."""

    protocol: int
    firmware: str
    board_id: int
    adc_bits: int
    dac_bits: int
    simulated: bool
    lockstep: bool
    sample_period_s: float  # the lock-step board's sample time; 0 for a free-running board
    device: str


@dataclass(frozen=True)
class Reading:
    """One sample from the board, in codes and in engineering units.

    Attributes
    ----------
    t_s
        Host time (monotonic) since the board was opened, when the reply arrived.
    board_time_s
        The board's own clock at the conversion (restarts when the board resets;
        virtual time on a lock-step simulated board).
    seq
        The board's sample sequence number (16 bits, wraps).
    adc_code, dac_code
        Raw ADC code, and the DAC code the board actually applies (0 while an
        interlock holds the heater off); :data:`NO_CODE` from a model-backed board.
    voltage_v
        Heater voltage of ``dac_code`` (the quantised, clamped value really applied).
    temperature_c
        Temperature from the calibration; NaN when the sensor is open or short.
    status
        The raw status bits (:class:`~thermo_casadi.board.protocol.Status`).
    reset_detected
        The board restarted since the previous reading (RESET flag, or the
        sequence number did not follow on).
    retries
        Re-sent requests it took to get this reading.
    extra
        The values of the board's further logged channels (``Channels.logged``, in order);
        empty for the DAQ board.
    """

    t_s: float
    board_time_s: float
    seq: int
    adc_code: int
    dac_code: int
    voltage_v: float
    temperature_c: float
    status: Status
    reset_detected: bool = False
    retries: int = 0
    extra: tuple[float, ...] = ()

    @classmethod
    def of_model(
        cls,
        temperature_c: float,
        voltage_v: float,
        *,
        k: int = 0,
        dt_s: float = 0.0,
        status: Status | None = None,
    ) -> Reading:
        """A reading from a board without codes (a model-backed plant, a test double).

        Parameters
        ----------
        temperature_c
            The measured temperature (NaN for a sensor fault).
        voltage_v
            The heater voltage applied from this sample on.
        k, dt_s
            Sample index and sample time: ``seq = k`` and ``t_s = board_time_s = k dt_s``.
        status
            Status bits (default: none set, i.e. heater off, no fault).

        Returns
        -------
        Reading
            With ``adc_code = dac_code = -1`` (no converter behind it).
        """
        return cls(
            t_s=k * dt_s,
            board_time_s=k * dt_s,
            seq=k & 0xFFFF,
            adc_code=NO_CODE,
            dac_code=NO_CODE,
            voltage_v=float(voltage_v),
            temperature_c=float(temperature_c),
            status=Status(0) if status is None else status,
        )

    @property
    def over_temperature_latched(self) -> bool:
        """The board's over-temperature cutoff has latched the heater off."""
        return bool(self.status & Status.OVER_TEMPERATURE)

    @property
    def sensor_open(self) -> bool:
        """ADC at the upper rail: the sensor is open (broken wire)."""
        return bool(self.status & Status.SENSOR_OPEN)

    @property
    def sensor_short(self) -> bool:
        """ADC at the lower rail: the sensor is shorted."""
        return bool(self.status & Status.SENSOR_SHORT)

    @property
    def sensor_fault(self) -> bool:
        """Open or short."""
        return self.sensor_open or self.sensor_short

    @property
    def watchdog_tripped(self) -> bool:
        """The board's watchdog switched the heater off since the last reply."""
        return bool(self.status & Status.WATCHDOG_TRIPPED)

    @property
    def fan_on(self) -> bool:
        """The fan is running."""
        return bool(self.status & Status.FAN_ON)

    @property
    def heater_on(self) -> bool:
        """A DAC code > 0 is applied."""
        return bool(self.status & Status.HEATER_ON)


@runtime_checkable
class EmulatedPort(Protocol):
    """A pyserial port with a board emulated behind it (``sim://``; a firmware emulator).

    :func:`open_board` hands such a port the plant, faults and clock before
    opening it, and takes the emulated chip's calibration from it; the
    driver needs nothing else of the emulator.
    """

    #: The running emulator while the port is open (``error``: why it stopped, else ``None``).
    emulator: Any

    def configure_emulation(self, *, plant: Any = None, faults: Any = None, clock: str | None = None) -> None:
        """Plant, faults and clock for the next ``open()`` (``None``: the URL's)."""
        ...

    def default_calibration(self) -> Calibration:
        """The emulated chip's true calibration (once the port is open)."""
        ...

    def open(self) -> None:
        """Start the emulator and open the port."""
        ...


@dataclass
class BoardStats:
    """Line statistics of one :class:`Board`."""

    requests: int = 0
    retries: int = 0
    timeouts: int = 0
    bad_frames: int = 0
    stale_frames: int = 0
    resets: int = 0


class Board:
    """A DAQ board behind a serial port.

    Parameters
    ----------
    port
        An open pyserial port (any ``serial.SerialBase``); the board owns it.
    calibration
        Code <-> units conversion (default: :class:`Calibration` defaults).
    timeout_s
        Time to wait for each reply before re-sending.
    retries
        Re-sends after a lost or corrupted reply; then :class:`BoardTimeout`
        or :class:`BoardProtocolError`.
    device
        Label for messages (the device name or URL).
    simulator
        The in-process emulated board behind ``port`` (``sim://``), stopped on close;
        its ``error`` is reported when it stops answering.
    port_lock
        The :class:`~.portlock.PortLock` held for ``port``, released on close.

    Notes
    -----
    Requests are serialised by a lock, so a GUI thread may call :meth:`read`
    while a control loop runs; each call still waits for its own reply.

    Raises
    ------
    ValueError
        On a non-positive timeout or negative retries.
    """

    def __init__(
        self,
        port: serial.SerialBase,
        *,
        calibration: Calibration | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
        device: str = "",
        simulator: Any = None,
        port_lock: PortLock | None = None,
    ) -> None:
        if retries < 0:
            raise ValueError(f"retries = {retries!r}: expected >= 0")
        self.port = port
        self.calibration = calibration or Calibration()
        self.retries = int(retries)
        self.device = device or str(getattr(port, "port", "") or "")
        self.simulator = simulator
        self._port_lock = port_lock
        self.stats = BoardStats()
        self.info: BoardInfo | None = None
        self._parser = FrameParser()
        # a random first tag: a new session's first request must not look like a retry of the
        # last request of the previous one (the board answers a repeated tag from its cache)
        self._tag = random.randrange(255)
        self._t0 = time.monotonic()
        self._last_seq: int | None = None
        self._closed = False
        self._lock = threading.RLock()  # one request at a time, whichever thread asks
        self.timeout_s = timeout_s

    # -- life cycle -------------------------------------------------------------
    def __enter__(self) -> Board:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Switch the heater off (best effort), then close the port and any simulator. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            with contextlib.suppress(BoardError):
                self.heater_off()
        finally:
            with contextlib.suppress(Exception):
                self.port.close()
            _release(self._port_lock)
            if self.simulator is not None:
                self.simulator.stop()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    @property
    def timeout_s(self) -> float:
        """Time to wait for each reply before re-sending (setting it reconfigures the port)."""
        return self._timeout_s

    @timeout_s.setter
    def timeout_s(self, value: float) -> None:
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"timeout_s = {value!r}: expected a number > 0")
        self._timeout_s = float(value)
        self.port.timeout = self._timeout_s
        self.port.write_timeout = self._timeout_s

    @property
    def channels(self) -> Channels:
        """Heater voltage 0..``v_max_v`` V in (``voltage_v``), the chip's temperature out, the sample time."""
        period = self.info.sample_period_s if self.info is not None else 0.0
        return daq_channels(float(self.calibration.v_max_v), float(period or 0.055))

    @property
    def max_call_time_s(self) -> float:
        """Longest a call can take before it raises: ``(retries + 1) * timeout_s``."""
        return (self.retries + 1) * self.timeout_s

    # -- the commands --------------------------------------------------------------
    def identify(self) -> BoardInfo:
        """Firmware version, board id, converter resolutions; also stored as :attr:`info`."""
        r = self._request(Identify())
        assert isinstance(r, IdentifyReply)
        self.info = BoardInfo(
            protocol=r.protocol,
            firmware=f"{r.fw_major}.{r.fw_minor}",
            board_id=r.board_id,
            adc_bits=r.adc_bits,
            dac_bits=r.dac_bits,
            simulated=bool(r.flags & 0x01),
            lockstep=bool(r.flags & 0x02),
            sample_period_s=r.sample_period_ms / 1000.0,
            device=self.device,
        )
        for name, bits, mine in (
            ("ADC", r.adc_bits, self.calibration.adc_bits),
            ("DAC", r.dac_bits, self.calibration.dac_bits),
        ):
            if bits != mine:
                raise BoardProtocolError(
                    f"{self.device}: board reports a {bits}-bit {name}, the calibration "
                    f"'{self.calibration.name}' assumes {mine} bits"
                )
        return self.info

    def exchange(self, voltage_v: float) -> Reading:
        """Set the heater voltage, then read the ADC, in one round trip.

        ``voltage_v`` is quantised to the DAC and clamped to ``[0, v_max_v]``
        (NaN gives 0); the returned :attr:`Reading.voltage_v` is what the
        board applies.
        """
        return self.exchange_code(self.calibration.volts_to_dac(voltage_v))

    def exchange_code(self, dac_code: int) -> Reading:
        """:meth:`exchange` with a raw DAC code (clamped to the calibration's limit)."""
        code = min(max(int(dac_code), 0), self.calibration.dac_limit)
        return self._reading(Exchange(code))

    def read(self) -> Reading:
        """Read the ADC without changing the DAC."""
        return self._reading(Read())

    def set_voltage(self, voltage_v: float) -> float:
        """Set the heater voltage without reading; returns the voltage now applied."""
        r = self._request(SetDac(self.calibration.volts_to_dac(voltage_v)))
        self._note_status(r.status)  # type: ignore[attr-defined]
        return self.calibration.dac_to_volts(r.dac_code)  # type: ignore[attr-defined]

    def heater_off(self) -> int:
        """DAC to 0 (with retries); returns the DAC code the board now applies (0)."""
        r = self._request(SetDac(0))
        self._note_status(r.status)  # type: ignore[attr-defined]
        return int(r.dac_code)  # type: ignore[attr-defined]

    def set_fan(self, on: bool) -> Status:
        """Switch the fan; returns the status byte."""
        r = self._request(SetFan(1 if on else 0))
        return self._note_status(r.status)  # type: ignore[attr-defined]

    def configure_watchdog(self, timeout_s: float) -> float:
        """Set the board's watchdog (0.01 .. 65.535 s); returns the timeout now in force, in s."""
        if not (math.isfinite(timeout_s) and 0.01 <= timeout_s <= 65.535):
            raise ValueError(f"watchdog timeout_s = {timeout_s!r}: expected 0.01 .. 65.535 s")
        r = self._request(Watchdog(round(timeout_s * 1000)))
        self._note_status(r.status)  # type: ignore[attr-defined]
        return r.timeout_ms / 1000.0  # type: ignore[attr-defined]

    def heartbeat(self) -> Status:
        """Feed the watchdog without changing anything; returns the status."""
        r = self._request(Heartbeat())
        return self._note_status(r.status)  # type: ignore[attr-defined]

    def clear_latch(self) -> Status:
        """Try to clear the over-temperature latch (it stays if the chip is still too hot)."""
        r = self._request(ClearLatch())
        return self._note_status(r.status)  # type: ignore[attr-defined]

    # -- internals ---------------------------------------------------------------
    def _note_status(self, status: int) -> Status:
        s = Status(status)
        if s & Status.RESET:
            self._last_seq = None
            self.stats.resets += 1
        return s

    def _reading(self, request: Message) -> Reading:
        retries_before = self.stats.retries
        r = self._request(request)
        assert isinstance(r, Sample)
        status = Status(r.status)
        reset = bool(status & Status.RESET)
        if self._last_seq is not None and r.seq != (self._last_seq + 1) & 0xFFFF:
            reset = True
        if reset:
            self.stats.resets += 1
        self._last_seq = r.seq
        cal = self.calibration
        return Reading(
            t_s=time.monotonic() - self._t0,
            board_time_s=r.time_ms / 1000.0,
            seq=r.seq,
            adc_code=r.adc_code,
            dac_code=r.dac_code,
            voltage_v=cal.dac_to_volts(r.dac_code),
            temperature_c=cal.code_to_celsius(r.adc_code),
            status=status,
            reset_detected=reset,
            retries=self.stats.retries - retries_before,
        )

    def _next_tag(self) -> int:
        self._tag = self._tag % 255 + 1  # 1..255; 0 is the board's "to whom it may concern"
        return self._tag

    def _request(self, request: Message) -> Message:
        with self._lock:
            return self._request_locked(request)

    def _request_locked(self, request: Message) -> Message:
        if self._closed and not isinstance(request, SetDac):
            raise BoardError(f"{self.device}: board is closed")
        expected = REPLY_TYPES[type(request)]
        tag = self._next_tag()
        data = encode(request, tag)
        name = type(request).__name__
        self.stats.requests += 1
        corrupted = False
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
            try:
                self.port.write(data)
            except serial.SerialTimeoutException:
                self.stats.timeouts += 1
                continue
            except (serial.SerialException, OSError) as exc:
                raise BoardError(f"{self.device}: write failed: {exc}") from exc
            outcome = self._await(tag, expected, request)
            if isinstance(outcome, Message):
                return outcome
            corrupted = corrupted or outcome == "bad"
        if corrupted:
            raise BoardProtocolError(
                f"{self.device}: no valid reply to {name} after {self.retries + 1} attempts "
                f"(corrupted or malformed replies; {self._parser.errors} bad frames so far)"
            )
        if self.simulator is not None and self.simulator.error is not None:
            raise BoardError(f"{self.device}: the simulated board crashed: {self.simulator.error!r}")
        raise BoardTimeout(
            f"{self.device}: no reply to {name} within {self.timeout_s:g} s, "
            f"{self.retries + 1} attempts ({self.max_call_time_s:g} s); is the board connected and powered?"
        )

    def _await(self, tag: int, expected: type[Message], request: Message) -> Message | str:
        """Wait for the reply with ``tag``: the message, ``"bad"`` (retry now) or ``"timeout"``."""
        port, parser = self.port, self._parser
        deadline = time.monotonic() + self.timeout_s
        errors_before = parser.errors
        while True:
            try:
                chunk = port.read(1)
                if chunk:
                    n = port.in_waiting
                    if n:
                        chunk += port.read(n)
            except (serial.SerialException, OSError) as exc:
                raise BoardError(f"{self.device}: read failed: {exc}") from exc
            if not chunk:
                self.stats.timeouts += 1
                parser.reset()
                return "bad" if parser.errors > errors_before else "timeout"
            for frame in parser.feed(chunk):
                if frame.tag != tag:
                    if frame.tag == 0 and frame.code == ErrorReply.CODE:
                        self.stats.bad_frames += 1
                        return "bad"  # the board got a broken frame: re-send at once
                    self.stats.stale_frames += 1  # a late reply to an earlier attempt
                    continue
                try:
                    msg = frame.message()
                except ProtocolError:
                    self.stats.bad_frames += 1
                    return "bad"
                if isinstance(msg, ErrorReply):
                    if msg.code == ErrorCode.BAD_CRC:
                        return "bad"
                    known = msg.code in ErrorCode._value2member_map_
                    reason = ErrorCode(msg.code).name if known else f"error {msg.code}"
                    raise BoardProtocolError(
                        f"{self.device}: board refused {type(request).__name__} "
                        f"payload {request.payload().hex() or '-'} ({reason})"
                    )
                if not isinstance(msg, expected):
                    self.stats.bad_frames += 1
                    return "bad"
                return msg
            if parser.errors > errors_before and not parser.pending:
                # a corrupted reply: re-send now rather than wait out the timeout (the
                # board answers a repeated tag from its cache, so nothing runs twice)
                self.stats.bad_frames += parser.errors - errors_before
                return "bad"
            if time.monotonic() > deadline:
                self.stats.timeouts += 1
                return "bad" if parser.errors > errors_before else "timeout"


def _as_calibration(calibration: Calibration | str | Path | None) -> Calibration | None:
    if calibration is None or isinstance(calibration, Calibration):
        return calibration
    return load_calibration(calibration)


def _release(lock: PortLock | None) -> None:
    if lock is not None:
        lock.release()


def open_board(
    device: str,
    *,
    plant: Any = None,
    faults: Any = None,
    clock: Clock | None = None,
    calibration: Calibration | str | Path | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    baudrate: int = DEFAULT_BAUDRATE,
    watchdog_s: float | None = None,
) -> Board:
    """Open a board on any pyserial port or URL, and identify it.

    Parameters
    ----------
    device
        A pyserial device or URL: ``/dev/ttyUSB0``, a pty path, ``socket://host:port``,
        ``sim://?plant=FILE&faults=FILE&clock=lockstep`` (the simulated board, see
        :mod:`thermo_casadi.board.urlhandler.protocol_sim`); a short form of
        :data:`SHORT_FORMS` (``sim`` = ``sim://``).
    plant
        Emulated boards only (:class:`EmulatedPort`): a plant file, a
        :class:`~thermo_casadi.board.simconfig.SimConfig` or a
        :class:`~thermo_casadi.model.HammersteinModel` (simulated with the default
        noise, limits and firmware); replaces the URL's ``plant``; default paper model 4.
    faults
        Emulated boards only: faults replacing the plant file's ``faults:`` (a file or
        :class:`~thermo_casadi.board.faults.Faults`).
    clock
        Emulated boards: ``"lockstep"`` or ``"realtime"`` (default: the URL's, else lock-step);
        ignored for hardware, which keeps its own time.
    calibration
        A calibration file or object. For an emulated board the default is the
        emulated chip's true calibration; for hardware, :class:`Calibration`'s defaults.
    timeout_s, retries
        Per-reply timeout and re-sends (see :class:`Board`).
    baudrate
        Line speed for real serial ports.
    watchdog_s
        If given, configure the board's watchdog to this timeout.

    Returns
    -------
    Board

    Raises
    ------
    ConfigError
        Bad plant, faults or calibration file, an unknown clock or URL option,
        or a plant given for a port that is not emulated.
    BoardError
        The port cannot be opened, or the board does not answer identify.
    """
    if is_tclab_device(device):  # another board and protocol: say so, not "no valid reply to Identify"
        raise ConfigError(
            f"{device}: a TCLab, not the DAQ board this command drives; experiment, run and gui drive a "
            "TCLab, calibrate (the DAQ chip's film) does not (docs/tclab.md)"
        )
    cal = _as_calibration(calibration)
    url = SHORT_FORMS.get(device, device)
    try:
        port = serial.serial_for_url(
            url, baudrate=baudrate, timeout=timeout_s, write_timeout=timeout_s, do_not_open=True
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise BoardError(f"{device}: cannot open serial port: {exc}") from exc
    emulated = isinstance(port, EmulatedPort)
    if emulated:
        port.configure_emulation(plant=plant, faults=faults, clock=clock)
    elif plant is not None or faults is not None:
        raise ConfigError(
            f"plant and faults apply to device 'sim' only, not to {device!r} (sim:// URLs take them too)"
        )
    lock = None
    if not emulated and os.path.exists(port.port or ""):  # a device node: one program at a time
        lock = PortLock(port.port).acquire()
        port.exclusive = True
    try:
        port.open()
    except ConfigError:
        _release(lock)
        raise
    except (serial.SerialException, OSError, ValueError) as exc:
        _release(lock)
        if "exclusively lock" in str(exc):
            raise BoardError(
                f"{device}: in use by another program (the port is locked); one program per port"
            ) from None
        raise BoardError(f"{device}: cannot open serial port: {exc}") from exc
    emulator = port.emulator if emulated else None
    if emulated:
        cal = cal or port.default_calibration()
    board = Board(
        port,
        calibration=cal,
        timeout_s=timeout_s,
        retries=retries,
        device=f"{device}:{port.emulator.port}" if emulated else device,
        simulator=emulator,
        port_lock=lock,
    )
    try:
        board.identify()
        board.heartbeat()  # consumes the power-on RESET flag: a later reset is news, this one is not
        board.stats.resets = 0
        if watchdog_s is not None:
            board.configure_watchdog(watchdog_s)
    except BaseException:
        board._closed = True  # nothing to switch off on a board that never answered
        with contextlib.suppress(Exception):
            port.close()
        _release(lock)
        raise
    return board

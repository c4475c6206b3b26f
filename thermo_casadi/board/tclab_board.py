"""The host side of a TCLab: its text protocol over a serial port, with the host's safety around it.

:func:`open_tclab` opens ``tclab:///dev/ttyACM0``, ``tclab://`` (found by
USB id) or the emulator ``tclabsim://...``, waits out the Uno's reset on
open, asks ``VER`` (1.x and 2.x sketches are told apart by it) and switches
both heaters off. :class:`TCLabBoard` sends one command line and reads its
one-line answer: a reply that is not what the command answers (line noise,
a half-read boot message) is skipped and counted, a missing one re-sent
(every command it sends is idempotent), and after the retries the board is
lost (``BoardTimeout``). Every way out -- :meth:`TCLabBoard.close`, a trip,
Ctrl-C or a stop signal (as ``KeyboardInterrupt`` through the ``with``), an
exception -- sends ``Q1 0``, ``Q2 0`` and ``X``: the sketch has no watchdog.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import time
from dataclasses import dataclass, field
from typing import Any

import serial

from ..channels import Channel, Channels
from ..errors import BoardError, BoardProtocolError, BoardTimeout, ConfigError, SafetyTrip
from .portlock import PortLock
from .tclab_plant import TCLabParams
from .tclab_ports import resolve_tclab_device
from .tclab_safety import TCLabLimits, TCLabSafety
from .urlhandler import register as _register_url_handlers

_register_url_handlers()

BAUDRATE = 115200
#: The shortest sample time: T1, T2 and two heater commands take ~4 round trips and 2.0.x's 10 reads each.
MIN_DT_S = 0.5
#: How long the host waits after opening the port: the Uno resets on DTR and boots for about 1 s.
BOOT_WAIT_S = 2.0
#: A numeric reply line: what Q1, Q2, R1, R2, T1, T2, P1, P2, LED answer.
NUMBER = re.compile(rb"^-?\d+(\.\d+)?$")
#: ``VER``'s line: ``TCLab Firmware 2.0.1 Arduino Uno``; lenient about the words around the
#: version, which the sketch's releases have worded differently.
VERSION = re.compile(rb"^TCLab\b\D*?(\d+)\.(\d+)((?:\.\d+)*)\s*(.*)$")

#: Host interlocks of the loop (``runtime.safety``) that fit a TCLab where a program sets none: its
#: own limits (70 C, 5 C/s, stuck sensor) trip first; a heater at 100 % warms T1 by about 1 C in the
#: first 30 s, so the "cannot control" window is minutes, not the DAQ chip's 2 s.
TCLAB_SAFETY: dict[str, float] = {
    "max_temperature_c": 70.0,
    "max_rate_c_per_s": 5.0,
    "runaway_window_s": 120.0,
    "min_rise_c": 1.0,
}


#: A TCLab's default controller: the default preset with the gains tuned for it (configs root).
DEFAULT_CONTROLLER = "tune/tclab_gains.json"


#: T1's mean heating and cooling rates on tclab_30_50_40 with the default controller (lock-step emulator,
#: default plant: +0.18 and -0.09 C/s), for a program's estimated duration.
RATES_C_PER_S = (0.18, 0.09)
#: "The error after a step" on a TCLab: 2 min (T1's time constants are minutes; tclab_30_50_40's spec).
ERROR_AFTER_S = 120.0


def tclab_channels(dt_s: float = 1.0) -> Channels:
    """A TCLab's channels: heater 1 in % (0..100 of the P1 limit) in, T1 in C out; heater 2, T2 logged.

    Parameters
    ----------
    dt_s
        The sample time, s.

    Returns
    -------
    Channels
        Columns ``heater1_pct``, ``command_pct``, ``heater2_pct``, ``t2_c``; no fan.
    """
    return Channels(
        Channel("heater1", "%"),
        0.0,
        100.0,
        Channel("T1", "C"),
        float(dt_s),
        logged=(Channel("heater2", "%"), Channel("T2", "C")),
        fan=False,
        safety=TCLAB_SAFETY,
        default_controller=DEFAULT_CONTROLLER,
        board_name="TCLab",
        rates_c_per_s=RATES_C_PER_S,
        error_after_s=ERROR_AFTER_S,
    )


@dataclass
class TCLabStats:
    """Line statistics of a TCLab board."""

    commands: int = 0
    retries: int = 0
    timeouts: int = 0
    garbage_lines: int = 0


@dataclass(frozen=True)
class TCLabReading:
    """One sample: the heaters as commanded, then both temperatures.

    Parameters
    ----------
    t_s
        Host monotonic time since open, s.
    q1_pct, q2_pct
        The heater commands the board confirmed (clipped to 0..100), %.
    t1_c, t2_c
        The sensors, C (the sketch's conversion of its ADC codes).
    """

    t_s: float
    q1_pct: float
    q2_pct: float
    t1_c: float
    t2_c: float


@dataclass
class TCLabInfo:
    """What ``VER`` said."""

    version: str
    major: int
    minor: int
    board: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


class TCLabBoard:
    """A TCLab on an open serial port (use :func:`open_tclab`).

    Parameters
    ----------
    port
        The open pyserial port.
    device
        Its name, for messages.
    timeout_s, retries
        Per-reply timeout and re-sends; a dead board raises :class:`BoardTimeout` after
        ``(retries + 1) * timeout_s``.
    limits
        The host's safety limits.
    port_lock
        Released on close.
    dt_s
        The sample time (one :meth:`sample` per ``dt_s``; 1 s by default, at least 0.5 s): the
        safety checks' clock counts samples, so a lock-step emulator and a real board agree.
    """

    def __init__(
        self,
        port: serial.SerialBase,
        device: str,
        *,
        timeout_s: float = 1.0,
        retries: int = 2,
        limits: TCLabLimits | None = None,
        port_lock: PortLock | None = None,
        dt_s: float = 1.0,
    ) -> None:
        self.dt_s = _check_dt(device, dt_s)
        self.samples = 0
        self.port = port
        self.device = device
        self.timeout_s = timeout_s
        self.retries = retries
        self.safety = TCLabSafety(limits)
        self.stats = TCLabStats()
        self.info: TCLabInfo | None = None
        self.channels = tclab_channels(self.dt_s)
        self._lock = port_lock
        self._t0 = time.monotonic()
        self._closed = False
        #: The emulator behind a ``tclabsim://`` port, else ``None``.
        self.emulator = getattr(port, "emulator", None)

    # -- the line ------------------------------------------------------------
    def command(self, text: str, pattern: re.Pattern[bytes] = NUMBER) -> bytes:
        """Send one command line and return its reply line (without the line end).

        Parameters
        ----------
        text
            The command, e.g. ``"Q1 50"``.
        pattern
            What a reply to it looks like; other lines are skipped as garbage.

        Returns
        -------
        bytes

        Raises
        ------
        BoardTimeout
            No reply of that shape after the retries.
        """
        if self._closed:
            raise BoardError(f"{self.device}: the TCLab is closed")
        self.stats.commands += 1
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
            self.port.reset_input_buffer()  # a late answer to an earlier try must not answer this one
            self.port.write(text.encode("ascii") + b"\n")
            deadline = time.monotonic() + self.timeout_s
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.port.timeout = left
                line = self.port.readline().strip()
                if not line:
                    if self.port.in_waiting == 0 and time.monotonic() >= deadline:
                        break
                    continue
                if pattern.match(line):
                    return line
                self.stats.garbage_lines += 1  # resync: skip the line, keep reading
            self.stats.timeouts += 1
        raise BoardTimeout(
            f"{self.device}: no reply to {text!r} after {self.retries + 1} tries "
            f"of {self.timeout_s:g} s (the TCLab is silent: cable, power, or a hung sketch)"
        )

    def number(self, text: str) -> float:
        """The numeric reply to ``text``."""
        return float(self.command(text))

    # -- the device ------------------------------------------------------------
    def identify(self) -> TCLabInfo:
        """Ask ``VER``; 1.x and 2.x sketches answer ``TCLab Firmware X.Y[.Z] BOARD``."""
        line = self.command("VER", VERSION)
        m = VERSION.match(line)
        assert m is not None
        version = b".".join((m.group(1), m.group(2))).decode() + m.group(3).decode()
        self.info = TCLabInfo(version, int(m.group(1)), int(m.group(2)), m.group(4).decode(errors="replace"))
        if self.info.major not in (1, 2):
            raise BoardProtocolError(f"{self.device}: TCLab firmware {version}: expected 1.x or 2.x")
        return self.info

    def set_heaters(self, q1_pct: float, q2_pct: float | None = None) -> tuple[float, float | None]:
        """Command heater 1 (and heater 2); returns what the board confirmed (clipped), %."""
        q1 = self.number(f"Q1 {_pct(q1_pct)}")
        q2 = None if q2_pct is None else self.number(f"Q2 {_pct(q2_pct)}")
        return q1, q2

    def temperatures(self) -> tuple[float, float]:
        """T1 and T2, C."""
        return self.number("T1"), self.number("T2")

    def sample(self, q1_pct: float, q2_pct: float = 0.0) -> TCLabReading:
        """Set both heaters, read both sensors, check the host's limits.

        Parameters
        ----------
        q1_pct, q2_pct
            Heater commands, % (the board clips to 0..100).

        Returns
        -------
        TCLabReading

        Raises
        ------
        SafetyTrip
            A limit was crossed: both heaters are off before it is raised.
        BoardTimeout
            The board stopped answering (heaters off attempted).
        """
        try:
            q1, q2 = self.set_heaters(q1_pct, q2_pct)
            t1, t2 = self.temperatures()
        except BoardError:
            self.heaters_off()
            raise
        reading = TCLabReading(time.monotonic() - self._t0, q1, float(q2 or 0.0), t1, t2)
        trip = self.safety.check(self.samples * self.dt_s, t1, t2, q1)
        self.samples += 1
        if trip is not None:
            self.heaters_off()
            raise SafetyTrip(*trip, reading=reading)
        return reading

    def off_sample(self) -> TCLabReading:
        """Both heaters to 0 (confirmed by the board), then both sensors: the last sample of a run.

        Not checked against the limits (the heaters are off); on a board error the
        plain :meth:`heaters_off` is tried and the error raised.
        """
        try:
            q1, q2 = self.set_heaters(0.0, 0.0)
            t1, t2 = self.temperatures()
        except BoardError:
            self.heaters_off()
            raise
        return TCLabReading(time.monotonic() - self._t0, q1, float(q2 or 0.0), t1, t2)

    def heaters_off(self) -> None:
        """``Q1 0``, ``Q2 0``, ``X``: each tried once even if another fails (never raises)."""
        for text, pattern in (("Q1 0", NUMBER), ("Q2 0", NUMBER), ("X", re.compile(rb"^Stop$"))):
            with contextlib.suppress(Exception):
                saved, self.retries = self.retries, 0
                try:
                    self.command(text, pattern)
                finally:
                    self.retries = saved

    def close(self) -> None:
        """Heaters off, then close the port and release its lock (idempotent)."""
        if self._closed:
            return
        try:
            self.heaters_off()
        finally:
            self._closed = True
            with contextlib.suppress(Exception):
                self.port.close()
            if self._lock is not None:
                self._lock.release()

    def __enter__(self) -> TCLabBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_dt(device: str, dt_s: float) -> float:
    if not dt_s >= MIN_DT_S:  # also refuses NaN
        raise ConfigError(f"{device}: sample time {dt_s!r} s: expected at least {MIN_DT_S} s")
    return dt_s


def _pct(value: float) -> str:
    if not math.isfinite(value):
        raise ValueError(f"heater command {value!r}: expected a finite %")
    return f"{min(max(value, 0.0), 100.0):g}"


def open_tclab(
    device: str = "tclab://",
    *,
    timeout_s: float = 1.0,
    retries: int = 2,
    boot_wait_s: float = BOOT_WAIT_S,
    limits: TCLabLimits | None = None,
    dt_s: float = 1.0,
    plant: TCLabParams | None = None,
) -> TCLabBoard:
    """Open a TCLab, wait out its reset, identify it and switch its heaters off.

    Parameters
    ----------
    device
        ``tclab://`` (found by USB id), ``tclab:///dev/ttyACM0``, or ``tclabsim://?...``.
    timeout_s, retries
        Per-reply timeout and re-sends.
    boot_wait_s
        Wait after opening (the Uno resets on DTR; the emulator's ``boot_s``, 1 s by default).
    limits
        The host's safety limits (default trip 70 C).
    dt_s
        The sample time, s (at least 0.5).
    plant
        ``tclabsim://`` only: the emulated unit's numbers (instead of the URL's ``plant=`` file),
        e.g. one unit of a spread (:mod:`thermo_casadi.robustness.tclab_spread`).

    Returns
    -------
    TCLabBoard

    Raises
    ------
    BoardError
        No such port, the port in use, or no answer to ``VER``.
    """
    _check_dt(device, dt_s)  # before the port is opened: nothing to close on a bad argument
    url = resolve_tclab_device(device)
    try:
        port = serial.serial_for_url(url, baudrate=BAUDRATE, timeout=timeout_s, do_not_open=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise BoardError(f"{device}: cannot open serial port: {exc}") from exc
    if plant is not None:
        if not hasattr(port, "configure_emulation"):
            raise BoardError(f"{device}: a plant applies to the emulator only (tclabsim://), not to a board")
        port.configure_emulation(plant=plant)
    lock = None
    if os.path.exists(port.port or ""):  # a device node: one program at a time
        lock = PortLock(port.port).acquire()
        port.exclusive = True
    try:
        port.open()
    except (serial.SerialException, OSError) as exc:
        if lock is not None:
            lock.release()
        raise BoardError(f"{device}: cannot open serial port: {exc}") from exc
    board = TCLabBoard(
        port, device, timeout_s=timeout_s, retries=retries, limits=limits, port_lock=lock, dt_s=dt_s
    )
    try:
        time.sleep(boot_wait_s)  # bytes sent before the boot loader hands over are lost
        port.reset_input_buffer()
        board.identify()
        board.heaters_off()
    except BaseException:
        board._closed = True  # nothing was switched on
        with contextlib.suppress(Exception):
            port.close()
        if lock is not None:
            lock.release()
        raise
    return board

"""The DAQ board's serial protocol: pure functions between bytes and messages.

Every frame, in both directions, is (``docs/protocol.md`` is the specification)::

    0x7E | LEN | TAG | CMD | PAYLOAD (LEN bytes) | CRC16 (2 bytes, big-endian)

``LEN`` counts payload bytes only (0..:data:`MAX_PAYLOAD`). The CRC is
CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF) over ``LEN, TAG,
CMD, PAYLOAD``. After the start byte, every byte equal to 0x7E or 0x7D is
sent as 0x7D followed by the byte XOR 0x20 (HDLC byte stuffing), so 0x7E
never appears inside a frame: a receiver that sees 0x7E always starts a new
frame, which makes re-synchronisation after garbage immediate and certain.

``TAG`` is chosen by the host per request and echoed in the reply; a retry
re-sends the same tag, and the board answers a repeated tag from its cached
reply without executing the command twice (at-most-once execution of
"set DAC then read ADC", which advances a lock-step board). Multi-byte fields
are big-endian, like the 8051's Keil C51 compiler lays them out.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields
from enum import IntEnum, IntFlag
from typing import ClassVar

SOF = 0x7E
ESC = 0x7D
ESC_XOR = 0x20
MAX_PAYLOAD = 16
PROTOCOL_VERSION = 1
#: Commands from the host have the high bit clear; a reply is ``command | REPLY``.
REPLY = 0x80


class Cmd(IntEnum):
    """Command codes (requests). Replies use ``code | 0x80``; 0xFF is an error."""

    IDENTIFY = 0x01
    READ = 0x02
    SET_DAC = 0x03
    SET_FAN = 0x04
    EXCHANGE = 0x05
    WATCHDOG = 0x06
    HEARTBEAT = 0x07
    CLEAR_LATCH = 0x08
    ERROR = 0x7F  # reply code 0xFF


class Status(IntFlag):
    """Bits of the status byte carried by every reply except identify and error."""

    OVER_TEMPERATURE = 0x01  # over-temperature cutoff latched: heater held off until CLEAR_LATCH
    SENSOR_OPEN = 0x02  # ADC at its upper rail
    SENSOR_SHORT = 0x04  # ADC at its lower rail
    WATCHDOG_TRIPPED = 0x08  # the watchdog switched the heater off (reported once, then cleared)
    RESET = 0x10  # the board (re)started since it last reported this (reported once)
    FAN_ON = 0x20
    HEATER_ON = 0x40  # the DAC code actually applied is > 0


class ErrorCode(IntEnum):
    """Codes of the error reply."""

    BAD_CRC = 1
    UNKNOWN_COMMAND = 2
    BAD_LENGTH = 3
    BAD_VALUE = 4


class ProtocolError(ValueError):
    """A frame could not be decoded (pure-function level; the driver maps it)."""


def crc16(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection); ``crc16(b"123456789") == 0x29B1``."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _table() -> tuple[int, ...]:
    out = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        out.append(crc)
    return tuple(out)


_CRC_TABLE = _table()


def crc16_fast(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """Table-driven :func:`crc16` (same result, used on the hot path)."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
    return crc


# -- messages -----------------------------------------------------------------
@dataclass(frozen=True)
class Message:
    """Base of all messages: knows its code and how to (un)pack its payload."""

    CODE: ClassVar[int]
    FORMAT: ClassVar[str] = ""  # struct format of the payload, big-endian

    def payload(self) -> bytes:
        """The payload bytes of this message."""
        return struct.pack(">" + self.FORMAT, *self._fields()) if self.FORMAT else b""

    def _fields(self) -> tuple:
        return tuple(getattr(self, f.name) for f in fields(self))

    @classmethod
    def from_payload(cls, payload: bytes) -> Message:
        """Decode ``payload``; raises :class:`ProtocolError` on a wrong length."""
        size = struct.calcsize(">" + cls.FORMAT)
        if len(payload) != size:
            raise ProtocolError(f"{cls.__name__}: payload of {len(payload)} bytes, expected {size}")
        return cls(*struct.unpack(">" + cls.FORMAT, payload)) if cls.FORMAT else cls()


# requests (host -> board)
@dataclass(frozen=True)
class Identify(Message):
    """Ask for firmware version, board id and converter resolutions."""

    CODE: ClassVar[int] = Cmd.IDENTIFY


@dataclass(frozen=True)
class Read(Message):
    """Read one ADC sample without changing the DAC."""

    CODE: ClassVar[int] = Cmd.READ


@dataclass(frozen=True)
class SetDac(Message):
    """Set the heater DAC code (0..2^dac_bits-1)."""

    CODE: ClassVar[int] = Cmd.SET_DAC
    FORMAT: ClassVar[str] = "H"
    dac_code: int


@dataclass(frozen=True)
class SetFan(Message):
    """Switch the fan on (1) or off (0)."""

    CODE: ClassVar[int] = Cmd.SET_FAN
    FORMAT: ClassVar[str] = "B"
    on: int


@dataclass(frozen=True)
class Exchange(Message):
    """Set the DAC code, then sample the ADC: one round trip per control sample."""

    CODE: ClassVar[int] = Cmd.EXCHANGE
    FORMAT: ClassVar[str] = "H"
    dac_code: int


@dataclass(frozen=True)
class Watchdog(Message):
    """Set the watchdog timeout in ms (10..65535): heater off when no valid frame arrives for that long."""

    CODE: ClassVar[int] = Cmd.WATCHDOG
    FORMAT: ClassVar[str] = "H"
    timeout_ms: int


@dataclass(frozen=True)
class Heartbeat(Message):
    """Do nothing but feed the watchdog and return the status."""

    CODE: ClassVar[int] = Cmd.HEARTBEAT


@dataclass(frozen=True)
class ClearLatch(Message):
    """Clear the over-temperature latch (it stays latched unless 10 C below the cutoff)."""

    CODE: ClassVar[int] = Cmd.CLEAR_LATCH


# replies (board -> host)
@dataclass(frozen=True)
class IdentifyReply(Message):
    """Protocol version, firmware version, board id, resolutions, flags (bit0 simulated, bit1 lock-step)."""

    CODE: ClassVar[int] = Cmd.IDENTIFY | REPLY
    FORMAT: ClassVar[str] = "BBBHBBBH"
    protocol: int
    fw_major: int
    fw_minor: int
    board_id: int
    adc_bits: int
    dac_bits: int
    flags: int
    sample_period_ms: int  # lock-step sample time; 0 on a free-running board


@dataclass(frozen=True)
class Sample(Message):
    """One sample: sequence number, board time, ADC code, applied DAC code, status."""

    CODE: ClassVar[int] = Cmd.READ | REPLY
    FORMAT: ClassVar[str] = "HIHHB"
    seq: int
    time_ms: int
    adc_code: int
    dac_code: int
    status: int


@dataclass(frozen=True)
class ExchangeReply(Sample):
    """The reply to :class:`Exchange`: the same fields as :class:`Sample`."""

    CODE: ClassVar[int] = Cmd.EXCHANGE | REPLY


@dataclass(frozen=True)
class DacReply(Message):
    """The DAC code now applied (0 while the heater is held off) and the status."""

    CODE: ClassVar[int] = Cmd.SET_DAC | REPLY
    FORMAT: ClassVar[str] = "HB"
    dac_code: int
    status: int


@dataclass(frozen=True)
class FanReply(Message):
    """The status after switching the fan (see ``Status.FAN_ON``)."""

    CODE: ClassVar[int] = Cmd.SET_FAN | REPLY
    FORMAT: ClassVar[str] = "B"
    status: int


@dataclass(frozen=True)
class WatchdogReply(Message):
    """The watchdog timeout now in force, in ms, and the status."""

    CODE: ClassVar[int] = Cmd.WATCHDOG | REPLY
    FORMAT: ClassVar[str] = "HB"
    timeout_ms: int
    status: int


@dataclass(frozen=True)
class HeartbeatReply(Message):
    """The status."""

    CODE: ClassVar[int] = Cmd.HEARTBEAT | REPLY
    FORMAT: ClassVar[str] = "B"
    status: int


@dataclass(frozen=True)
class ClearLatchReply(Message):
    """The status after trying to clear the latch."""

    CODE: ClassVar[int] = Cmd.CLEAR_LATCH | REPLY
    FORMAT: ClassVar[str] = "B"
    status: int


@dataclass(frozen=True)
class ErrorReply(Message):
    """The board could not execute a request: an :class:`ErrorCode` and the offending command."""

    CODE: ClassVar[int] = Cmd.ERROR | REPLY
    FORMAT: ClassVar[str] = "BB"
    code: int
    command: int


MESSAGE_TYPES: dict[int, type[Message]] = {
    cls.CODE: cls
    for cls in (
        Identify,
        Read,
        SetDac,
        SetFan,
        Exchange,
        Watchdog,
        Heartbeat,
        ClearLatch,
        IdentifyReply,
        Sample,
        ExchangeReply,
        DacReply,
        FanReply,
        WatchdogReply,
        HeartbeatReply,
        ClearLatchReply,
        ErrorReply,
    )
}
#: The reply type each request expects.
REPLY_TYPES: dict[type[Message], type[Message]] = {
    Identify: IdentifyReply,
    Read: Sample,
    SetDac: DacReply,
    SetFan: FanReply,
    Exchange: ExchangeReply,
    Watchdog: WatchdogReply,
    Heartbeat: HeartbeatReply,
    ClearLatch: ClearLatchReply,
}


@dataclass(frozen=True)
class Frame:
    """A decoded frame: tag, command code and raw payload (already CRC-checked)."""

    tag: int
    code: int
    payload: bytes

    def message(self) -> Message:
        """Decode the payload into the message type of ``code``.

        Raises
        ------
        ProtocolError
            Unknown code or a payload of the wrong length.
        """
        cls = MESSAGE_TYPES.get(self.code)
        if cls is None:
            raise ProtocolError(f"unknown command code 0x{self.code:02X}")
        return cls.from_payload(self.payload)


def _stuff(body: bytes) -> bytes:
    if SOF not in body and ESC not in body:
        return body
    out = bytearray()
    for b in body:
        if b in (SOF, ESC):
            out += bytes((ESC, b ^ ESC_XOR))
        else:
            out.append(b)
    return bytes(out)


def encode_frame(tag: int, code: int, payload: bytes = b"") -> bytes:
    """Bytes on the wire for one frame (start byte, stuffed body and CRC).

    Raises
    ------
    ValueError
        Tag or code outside 0..255, or a payload longer than :data:`MAX_PAYLOAD`.
    """
    if not 0 <= tag <= 0xFF or not 0 <= code <= 0xFF:
        raise ValueError(f"tag {tag} and code {code} must be in 0..255")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes: at most {MAX_PAYLOAD} allowed")
    body = bytes((len(payload), tag, code)) + bytes(payload)
    return bytes((SOF,)) + _stuff(body + crc16_fast(body).to_bytes(2, "big"))


def encode(message: Message, tag: int = 0) -> bytes:
    """Bytes on the wire for ``message`` with ``tag``."""
    return encode_frame(tag, message.CODE, message.payload())


def decode(data: bytes) -> tuple[int, Message]:
    """Decode exactly one complete frame into ``(tag, message)``.

    Raises
    ------
    ProtocolError
        If ``data`` is not exactly one valid frame.
    """
    parser = FrameParser()
    frames = parser.feed(data)
    if len(frames) != 1 or parser.pending or parser.errors:
        raise ProtocolError(f"expected exactly one valid frame in {data.hex(' ')}")
    return frames[0].tag, frames[0].message()


class FrameParser:
    """Incremental parser: feed it any bytes, get the valid frames back.

    It never raises on input: garbage, bad CRCs and impossible lengths are
    counted in :attr:`errors` and skipped. Because 0x7E never occurs inside a
    stuffed frame, a start byte always begins a new frame, so the frame after
    any garbage is always recovered.
    """

    __slots__ = ("_buf", "_escape", "_in_frame", "_need", "crc_errors", "errors", "garbage_bytes")

    def __init__(self) -> None:
        self._buf = bytearray()
        self._in_frame = False
        self._escape = False
        self._need = 0
        self.errors = 0  # frames dropped for a bad CRC, bad length or broken escape
        self.crc_errors = 0  # of which: complete frames whose CRC failed (the board answers BAD_CRC)
        self.garbage_bytes = 0  # bytes seen outside any frame

    @property
    def pending(self) -> bool:
        """Whether a frame has started but is not complete."""
        return self._in_frame

    def reset(self) -> None:
        """Forget any partial frame (e.g. after a timeout)."""
        self._in_frame = False
        self._escape = False
        self._buf.clear()

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        """Consume ``data`` and return the frames completed by it, in order."""
        out: list[Frame] = []
        buf = self._buf
        for b in data:
            if b == SOF:
                if self._in_frame and buf:
                    self.errors += 1  # a frame cut short by a new start byte
                self._in_frame, self._escape, self._need = True, False, 0
                buf.clear()
                continue
            if not self._in_frame:
                self.garbage_bytes += 1
                continue
            if self._escape:
                self._escape = False
                b ^= ESC_XOR
                if b not in (SOF, ESC):  # only the two special bytes may be escaped
                    self._drop()
                    continue
            elif b == ESC:
                self._escape = True
                continue
            buf.append(b)
            if len(buf) == 1:
                if b > MAX_PAYLOAD:
                    self._drop()
                    continue
                self._need = b + 5  # LEN TAG CMD PAYLOAD CRC CRC
            elif len(buf) == self._need:
                body = bytes(buf[:-2])
                if crc16_fast(body) == int.from_bytes(buf[-2:], "big"):
                    out.append(Frame(tag=body[1], code=body[2], payload=body[3:]))
                else:
                    self.errors += 1
                    self.crc_errors += 1
                self._in_frame = False
                buf.clear()
        return out

    def _drop(self) -> None:
        self.errors += 1
        self._in_frame = False
        self._escape = False
        self._buf.clear()

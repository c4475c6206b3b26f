"""The frame protocol: every frame round-trips, the parser survives anything, the CRC catches bit errors."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thermo_casadi.board import protocol as p

#: One example of every message type, with values that exercise byte stuffing (0x7E, 0x7D).
EXAMPLES: list[p.Message] = [
    p.Identify(),
    p.Read(),
    p.SetDac(0x7E7D),
    p.SetFan(1),
    p.Exchange(2457),
    p.Watchdog(500),
    p.Heartbeat(),
    p.ClearLatch(),
    p.IdentifyReply(1, 1, 0, 0x5151, 16, 12, 3, 55),
    p.Sample(0xFFFF, 0x7E7E7E7E, 46233, 4095, int(p.Status.RESET | p.Status.FAN_ON)),
    p.ExchangeReply(7, 385, 0x7D7E, 2457, int(p.Status.HEATER_ON)),
    p.DacReply(2457, 0x40),
    p.FanReply(0x20),
    p.WatchdogReply(500, 0),
    p.HeartbeatReply(0x08),
    p.ClearLatchReply(0x01),
    p.ErrorReply(p.ErrorCode.UNKNOWN_COMMAND, 0x33),
]


def test_every_message_type_has_an_example() -> None:
    assert {type(m) for m in EXAMPLES} == set(p.MESSAGE_TYPES.values())


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: type(m).__name__)
@pytest.mark.parametrize("tag", [0, 1, 0x7E, 0x7D, 255])
def test_round_trip(message: p.Message, tag: int) -> None:
    data = p.encode(message, tag)
    assert data[0] == p.SOF and p.SOF not in data[1:]  # stuffing keeps the start byte unique
    assert p.decode(data) == (tag, message)


def test_crc_check_value_and_table() -> None:
    assert p.crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE check value
    data = bytes(range(256))
    assert p.crc16_fast(data) == p.crc16(data)


def test_documented_example_bytes() -> None:
    # the byte-level examples of docs/protocol.md
    assert p.encode(p.Identify(), 1).hex(" ") == "7e 00 01 01 ef 8c"
    assert p.encode(p.Exchange(2457), 9).hex(" ") == "7e 02 09 05 09 99 e5 00"
    assert p.encode(p.Exchange(126), 9).hex(" ") == "7e 02 09 05 00 7d 5e d2 51"


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: type(m).__name__)
def test_crc_catches_every_single_bit_error(message: p.Message) -> None:
    body = bytes((len(message.payload()), 5, message.CODE)) + message.payload()
    good = p.crc16(body)
    frame = body + good.to_bytes(2, "big")
    for i in range(len(frame) * 8):
        bad = bytearray(frame)
        bad[i // 8] ^= 1 << (i % 8)
        assert p.crc16(bytes(bad[:-2])) != int.from_bytes(bad[-2:], "big"), f"bit {i} undetected"


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: type(m).__name__)
def test_single_bit_errors_on_the_wire_never_yield_a_frame(message: p.Message) -> None:
    wire = p.encode(message, 5)
    for i in range(8, len(wire) * 8):  # every bit after the start byte, incl. stuffing bytes
        bad = bytearray(wire)
        bad[i // 8] ^= 1 << (i % 8)
        parser = p.FrameParser()
        assert parser.feed(bytes(bad)) == [], f"bit {i} flipped still gave a frame"


def test_parser_reports_wrong_payload_length_and_unknown_code() -> None:
    (frame,) = p.FrameParser().feed(p.encode_frame(3, p.Cmd.SET_DAC, b"\x01"))
    with pytest.raises(p.ProtocolError, match="expected 2"):
        frame.message()
    (frame,) = p.FrameParser().feed(p.encode_frame(3, 0x42, b""))
    with pytest.raises(p.ProtocolError, match="unknown command code 0x42"):
        frame.message()
    with pytest.raises(ValueError, match="at most 16"):
        p.encode_frame(1, 1, bytes(17))


def test_frames_split_at_every_byte_boundary() -> None:
    stream = b"".join(p.encode(m, i + 1) for i, m in enumerate(EXAMPLES))
    parser = p.FrameParser()
    frames = []
    for b in stream:
        frames += parser.feed(bytes((b,)))
    assert [f.message() for f in frames] == EXAMPLES


@settings(max_examples=400, deadline=None)
@given(
    garbage=st.binary(max_size=200),
    message=st.sampled_from(EXAMPLES),
    tag=st.integers(0, 255),
    cut=st.integers(0, 40),
)
def test_parser_never_crashes_and_resyncs_on_the_next_valid_frame(
    garbage: bytes, message: p.Message, tag: int, cut: int
) -> None:
    parser = p.FrameParser()
    frames = parser.feed(garbage[:cut])  # in two pieces: state carries across feeds
    frames += parser.feed(garbage[cut:] + p.encode(message, tag))
    assert frames, "the valid frame after the garbage was lost"
    assert frames[-1].tag == tag and frames[-1].message() == message
    assert not parser.pending


def test_every_byte_example_in_the_spec_decodes_and_re_encodes(repo) -> None:
    import re

    text = (repo / "docs" / "protocol.md").read_text()
    examples = re.findall(r"^\| [^|]+ \| `(7e[0-9a-f ]+)` \|$", text, flags=re.M)
    assert len(examples) == 18
    kinds = set()
    for hexbytes in examples:
        data = bytes.fromhex(hexbytes)
        tag, message = p.decode(data)
        assert p.encode(message, tag) == data
        kinds.add(type(message))
    assert kinds == set(p.MESSAGE_TYPES.values())  # every frame type is documented

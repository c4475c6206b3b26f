"""Fault injection for the simulated board (``faults:`` in a plant file, or ``--faults FILE``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from ..config import ConfigReader

_PROBS = ("drop_prob", "corrupt_prob", "garbage_prob")
#: The line faults with a time window: ``<name>_from_s`` .. ``<name>_until_s`` (board time).
WINDOWED = ("drop", "corrupt", "garbage", "delay")
_TIMES = (
    "stop_answering_at_s",
    "reset_at_s",
    "sensor_open_at_s",
    "sensor_short_at_s",
    "heater_detached_at_s",
)


@dataclass(frozen=True)
class Faults:
    """What goes wrong, and when (times are board time since start, in s; ``inf`` = never).

    Parameters
    ----------
    drop_prob
        Probability that a request is lost before the board sees it, and
        (independently) that its reply is lost.
    corrupt_prob
        Probability that one random bit of a reply is flipped.
    garbage_prob
        Probability that 1-8 random bytes precede a reply.
    delay_ms
        Extra delay before every reply (wall-clock, in both clocks).
    drop_from_s, drop_until_s, corrupt_from_s, corrupt_until_s, garbage_from_s, garbage_until_s, \
delay_from_s, delay_until_s
        The window of board time in which each line fault acts (default: from
        the start, for ever); outside it the line is clean.
    stop_answering_at_s
        From then on the board is dead: no replies, heater off.
    reset_at_s
        The board restarts once: sequence number back to 0, DAC 0, fan off,
        watchdog back to its default, latches cleared, RESET flag set.
    sensor_open_at_s, sensor_short_at_s
        The sensor reads at the ADC's upper / lower rail from then on.
    heater_detached_at_s
        From then on no heater power reaches the chip (the board does not notice).
    """

    drop_prob: float = 0.0
    corrupt_prob: float = 0.0
    garbage_prob: float = 0.0
    delay_ms: float = 0.0
    drop_from_s: float = 0.0
    drop_until_s: float = math.inf
    corrupt_from_s: float = 0.0
    corrupt_until_s: float = math.inf
    garbage_from_s: float = 0.0
    garbage_until_s: float = math.inf
    delay_from_s: float = 0.0
    delay_until_s: float = math.inf
    stop_answering_at_s: float = math.inf
    reset_at_s: float = math.inf
    sensor_open_at_s: float = math.inf
    sensor_short_at_s: float = math.inf
    heater_detached_at_s: float = math.inf

    @property
    def any(self) -> bool:
        """Whether any fault is configured."""
        return self != Faults()

    def active(self, fault: str, board_time_s: float) -> bool:
        """Whether line fault ``fault`` (one of :data:`WINDOWED`) acts at ``board_time_s``."""
        return getattr(self, f"{fault}_from_s") <= board_time_s < getattr(self, f"{fault}_until_s")

    def to_dict(self) -> dict[str, float | None]:
        """Only the configured entries (``inf`` left out)."""
        default = Faults()
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) != getattr(default, f.name)
        }


FAULT_KEYS = tuple(f.name for f in fields(Faults))


def faults_from_reader(reader: ConfigReader) -> Faults:
    """Read a ``faults:`` mapping (all keys optional)."""
    reader.check_keys(FAULT_KEYS)
    kw: dict[str, float] = {}
    for key in _PROBS:
        if reader.has(key):
            kw[key] = reader.number(key, minimum=0.0, maximum=1.0)
    if reader.has("delay_ms"):
        kw["delay_ms"] = reader.number("delay_ms", minimum=0.0, maximum=60_000.0)
    for key in _TIMES:
        if reader.has(key):
            kw[key] = reader.number(key, minimum=0.0)
    for name in WINDOWED:
        start, until = f"{name}_from_s", f"{name}_until_s"
        if reader.has(start):
            kw[start] = reader.number(start, minimum=0.0)
        if reader.has(until):
            kw[until] = reader.number(until, minimum=kw.get(start, 0.0), exclusive_minimum=True)
    return Faults(**kw)


def load_faults(path: str | Path) -> Faults:
    """Read a faults YAML file: either the mapping itself or a file with a top-level ``faults:`` key."""
    reader = ConfigReader.from_file(path, "faults")
    if set(reader.data) == {"faults"}:
        reader = reader.section("faults")
    return faults_from_reader(reader)

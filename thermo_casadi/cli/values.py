"""Range-checked command-line values, as ``argparse`` types.

A bad value is refused while the command line is parsed, before a board is
opened or a heater switched on, in one line that names the option, the value
and what is allowed (``thermo-casadi run: error: argument --final-hold:
-5.0: expected a number >= 0 (s)``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

#: The board protocol's watchdog range: 10 .. 65535 ms.
WATCHDOG_MIN_S = 0.010
WATCHDOG_MAX_S = 65.535


def number(
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    exclusive_minimum: bool = False,
    unit: str = "",
) -> Callable[[str], float]:
    """An ``argparse`` type: a finite float within ``[minimum, maximum]`` (``> minimum`` if exclusive)."""
    bounds = []
    if minimum is not None:
        bounds.append(f"{'>' if exclusive_minimum else '>='} {minimum:g}")
    if maximum is not None:
        bounds.append(f"<= {maximum:g}")
    allowed = (
        "a finite number" + (" " + " and ".join(bounds) if bounds else "") + (f" ({unit})" if unit else "")
    )

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {allowed}") from None
        low_ok = minimum is None or (value > minimum if exclusive_minimum else value >= minimum)
        if not (math.isfinite(value) and low_ok and (maximum is None or value <= maximum)):
            raise argparse.ArgumentTypeError(f"{text}: expected {allowed}")
        return value

    parse.__name__ = "number"  # argparse names the type in its own messages
    return parse


def integer(minimum: int) -> Callable[[str], int]:
    """An ``argparse`` type: a whole number ``>= minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= {minimum}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text}: expected a whole number >= {minimum}")
        return value

    parse.__name__ = "integer"
    return parse


#: Durations and holds: no negative times.
seconds = number(0.0, unit="s")
#: Sample times, time constants, horizons: strictly positive.
positive_seconds = number(0.0, exclusive_minimum=True, unit="s")
#: The board watchdog, within what the protocol can carry.
watchdog_seconds = number(WATCHDOG_MIN_S, WATCHDOG_MAX_S, unit="s, the protocol's 10 .. 65535 ms")
#: A heater limit.
positive_volts = number(0.0, exclusive_minimum=True, unit="V")
#: A temperature a user can mean for a chip in air (below absolute zero or above 1000 C is a typo).
celsius = number(-273.15, 1000.0, unit="C")


def folder(text: str) -> Path:
    """An ``argparse`` type: a path that is a folder or does not exist yet (not a file)."""
    path = Path(text)
    for p in (path, *path.parents):
        if p.exists() and not p.is_dir():
            where = "" if p == path else f" ({p} is a file)"
            raise argparse.ArgumentTypeError(f"{text!r}: is a file{where}; expected a folder")
    return path


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block) and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``PROG: error: MESSAGE (see PROG --help)`` on stderr and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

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


def _parse_doc(summary: str, kind: str) -> str:
    """The numpydoc docstring of a generated ``argparse`` type."""
    return (
        f"{summary}\n\n    Parameters\n    ----------\n    text\n        The option's value.\n\n"
        f"    Returns\n    -------\n    {kind}\n"
        "        The value; ``argparse.ArgumentTypeError`` if out of range.\n"
    )


def number(
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    exclusive_minimum: bool = False,
    unit: str = "",
) -> Callable[[str], float]:
    """An ``argparse`` type: a finite float within ``[minimum, maximum]`` (``> minimum`` if exclusive).

    Parameters
    ----------
    minimum, maximum
        Bounds (``None``: unbounded on that side).
    exclusive_minimum
        Require ``value > minimum`` instead of ``>=``.
    unit
        Named in the message (``s``, ``V``, ``C``).

    Returns
    -------
    callable
        ``str -> float``, raising ``argparse.ArgumentTypeError`` with the value and the range.
    """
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
    parse.__doc__ = _parse_doc(f"``text`` as a float: {allowed}.", "float")
    return parse


def integer(minimum: int) -> Callable[[str], int]:
    """An ``argparse`` type: a whole number ``>= minimum``.

    Parameters
    ----------
    minimum
        Smallest value accepted.

    Returns
    -------
    callable
        ``str -> int``, raising ``argparse.ArgumentTypeError`` with the value.
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= {minimum}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text}: expected a whole number >= {minimum}")
        return value

    parse.__name__ = "integer"
    parse.__doc__ = _parse_doc(f"``text`` as a whole number >= {minimum}.", "int")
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
    """An ``argparse`` type: a path that is a folder or does not exist yet (not a file).

    Parameters
    ----------
    text
        The option's value.

    Returns
    -------
    Path
        The path, unchanged.

    Raises
    ------
    argparse.ArgumentTypeError
        If the path, or a parent of it, is an existing file.
    """
    path = Path(text)
    for p in (path, *path.parents):
        if p.exists() and not p.is_dir():
            where = "" if p == path else f" ({p} is a file)"
            raise argparse.ArgumentTypeError(f"{text!r}: is a file{where}; expected a folder")
    return path


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block) and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``PROG: error: MESSAGE (see PROG --help)`` on stderr and exit 2.

        Parameters
        ----------
        message
            What argparse found wrong.
        """
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

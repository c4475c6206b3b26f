"""One exception hierarchy for the whole package.

Every error a user can cause derives from :class:`ThermoCasadiError`, so a
command-line front end can catch it, print the message and exit non-zero
without a traceback. Messages say what to fix: the file, the key, the value
and what is allowed.
"""

from __future__ import annotations


class ThermoCasadiError(Exception):
    """Base class of every error raised on purpose by thermo_casadi."""


class ConfigError(ThermoCasadiError, ValueError):
    """A configuration file or value is invalid (names file, key and value)."""


class IdentificationError(ThermoCasadiError):
    """The identification problem cannot be posed or solved with the given data."""


class BoardError(ThermoCasadiError, IOError):
    """Communication with the DAQ board failed."""


class BoardTimeout(BoardError):
    """The board did not answer in time, even after the allowed retries."""


class BoardProtocolError(BoardError):
    """The board answered with a malformed, corrupted or unexpected frame."""


class SafetyTrip(ThermoCasadiError):
    """A safety interlock switched the heater off.

    ``reading`` is the sample that tripped when a board's own host limits tripped
    (the loop logs it as the ``trip`` row), else ``None``.
    """

    def __init__(self, reason: str, detail: str = "", reading: object = None) -> None:
        self.reason = reason
        self.detail = detail
        self.reading = reading
        super().__init__(f"safety trip: {reason}" + (f" ({detail})" if detail else ""))


class CodegenError(ThermoCasadiError):
    """Generating, compiling or loading controller C code failed."""


class MissingDependency(ThermoCasadiError, ImportError):
    """An optional package a feature needs is not installed (the message names the pip extra)."""

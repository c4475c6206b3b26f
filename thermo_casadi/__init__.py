"""thermo_casadi: a CasADi workbench for fast thermal microsystems (micro-PCR chips).

From a step test on the chip to a tuned, code-generated controller running a
PCR program: Hammerstein models, prediction-error identification, ITSE-tuned
linearizing PI control, a serial DAQ board and a simulated one.
"""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    # the version is looked up on first use: importlib.metadata costs ~0.1 s, which
    # `thermo-casadi --help` should not pay (see docs/architecture.md, CLI start-up)
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("thermo_casadi")
        except PackageNotFoundError:  # running from a source tree that was never installed
            value = "0.0.0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""thermo_casadi: a CasADi workbench for fast thermal microsystems (micro-PCR chips).

From a step test on the chip to a tuned, code-generated controller running a
PCR program: Hammerstein models, prediction-error identification, ITSE-tuned
linearizing PI control, a serial DAQ board and a simulated one.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("thermo_casadi")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]

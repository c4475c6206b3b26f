"""The DAQ board's firmware: C for the AT89C2051 (sdcc), its build, and the same C as a board.

``src/`` holds the sources (protocol, board logic, HAL, and ``mcu.h``, the only
file that differs between sdcc and the host build). :mod:`.boardfile` reads a
board YAML into the constants the build bakes in, :mod:`.build` runs sdcc,
:mod:`.models` holds pin-level models of the AD7715 and DAC8043,
:mod:`.hostboard` runs the gcc-compiled firmware against them as a board, and
:mod:`.s51` runs the sdcc binary in the ucsim instruction-set simulator.
"""

from .boardfile import BoardSpec, default_board_spec, load_board_spec
from .build import BuildResult, build_firmware

__all__ = ["BoardSpec", "BuildResult", "build_firmware", "default_board_spec", "load_board_spec"]

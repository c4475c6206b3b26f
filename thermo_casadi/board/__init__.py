"""The DAQ board: frame protocol, pyserial driver, calibration and the simulated board."""

from .calibration import Calibration, load_calibration, save_calibration, two_point
from .driver import Board, BoardInfo, Reading, open_board
from .faults import Faults, load_faults
from .protocol import Status
from .simconfig import SimConfig, default_sim_config, load_sim_config
from .simulated import Firmware, SimulatedBoard

__all__ = [
    "Board",
    "BoardInfo",
    "Calibration",
    "Faults",
    "Firmware",
    "Reading",
    "SimConfig",
    "SimulatedBoard",
    "Status",
    "default_sim_config",
    "load_calibration",
    "load_faults",
    "load_sim_config",
    "open_board",
    "save_calibration",
    "two_point",
]

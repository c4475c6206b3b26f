"""Simulated chip physics: a Hammerstein model or a two-node thermal network.

A plant is the chip alone: heater voltage in (already through the DAC and
supply), true sensor-node temperature out. Sensor noise, converters, firmware
and faults belong to the simulated board (:mod:`thermo_casadi.board.simulated`).
"""

from .base import Plant
from .hammerstein import HammersteinPlant
from .network import NetworkParams, ThermalNetworkPlant

__all__ = ["HammersteinPlant", "NetworkParams", "Plant", "ThermalNetworkPlant"]

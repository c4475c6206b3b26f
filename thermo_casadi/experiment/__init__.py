"""Experiments on a board: step, PRBS and multi-level tests, open loop or under a simple PI."""

from .config import ExperimentConfig, load_experiment
from .runner import ExperimentResult, run_experiment
from .signals import multilevel, prbs_bits, step

__all__ = [
    "ExperimentConfig",
    "ExperimentResult",
    "load_experiment",
    "multilevel",
    "prbs_bits",
    "run_experiment",
    "step",
]

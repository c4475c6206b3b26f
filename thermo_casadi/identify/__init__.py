"""Identification of Hammerstein models by the prediction-error (output-error) method.

``fit(structure, datasets, FitOptions(...))`` returns an
:class:`IdentificationResult`; :func:`run_job` runs a YAML job over several
structures, selects one and writes ``result.json``, model YAMLs and plots.
"""

from .data import Experiment, check_dataset, check_experiments
from .fit import FitOptions, fit, simulate_experiment
from .lm import LMOptions, SolverReport, levenberg_marquardt
from .result import IdentificationResult, Trace

__all__ = [
    "Experiment",
    "FitOptions",
    "IdentificationResult",
    "LMOptions",
    "SolverReport",
    "Trace",
    "check_dataset",
    "check_experiments",
    "fit",
    "levenberg_marquardt",
    "simulate_experiment",
]

"""Identification of Hammerstein models by the prediction-error (output-error) method.

``fit(structure, datasets, FitOptions(...))`` returns an
:class:`IdentificationResult`; :func:`load_job` / :func:`run_job` run a YAML
job over several structures, select one and write ``result.json``, model
YAMLs and plots (see ``docs/identification.md``).
"""

from ..lm import LMOptions, SolverReport, levenberg_marquardt
from .data import Experiment, check_dataset, check_experiments
from .fit import FitOptions, fit, simulate_experiment
from .job import Job, JobResult, ModelSpec, Selection, load_job, run_job, select_model
from .report import comparison_table, write_outputs
from .result import IdentificationResult, Trace
from .synthetic import ClosedLoopSettings, closed_loop_dataset

__all__ = [
    "ClosedLoopSettings",
    "Experiment",
    "FitOptions",
    "IdentificationResult",
    "Job",
    "JobResult",
    "LMOptions",
    "ModelSpec",
    "Selection",
    "SolverReport",
    "Trace",
    "check_dataset",
    "check_experiments",
    "closed_loop_dataset",
    "comparison_table",
    "fit",
    "levenberg_marquardt",
    "load_job",
    "run_job",
    "select_model",
    "simulate_experiment",
    "write_outputs",
]

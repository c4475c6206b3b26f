"""Hammerstein models: structure, exact ZOH discretisation, simulation, analysis, YAML."""

from .hammerstein import HammersteinModel, SimulationResult, check_params
from .io import load_model, model_from_reader, save_model, structure_from_reader
from .paper import TABLE1, default_model, paper_model
from .structure import Structure

__all__ = [
    "TABLE1",
    "HammersteinModel",
    "SimulationResult",
    "Structure",
    "check_params",
    "default_model",
    "load_model",
    "model_from_reader",
    "paper_model",
    "save_model",
    "structure_from_reader",
]

"""Time-optimal limits of temperature transitions (CasADi optimal control problems)."""

from .continuous import ContinuousSolution, solve_continuous
from .grid import GridProblem, GridSolution, prediction_matrices
from .inverse import q_max, v_of_q, v_of_q_array
from .limits import PCR_TRANSITIONS, LimitOptions, TransitionLimit, minimum_times, transition_limit

__all__ = [
    "PCR_TRANSITIONS",
    "ContinuousSolution",
    "GridProblem",
    "GridSolution",
    "LimitOptions",
    "TransitionLimit",
    "minimum_times",
    "prediction_matrices",
    "q_max",
    "solve_continuous",
    "transition_limit",
    "v_of_q",
    "v_of_q_array",
]

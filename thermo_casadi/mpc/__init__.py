"""Model predictive control of a Hammerstein thermal model (QP in q, offset-free, with preview)."""

from .controller import MpcController, Preview, sequencer_preview, solve_time_stats
from .estimator import DisturbanceKalmanFilter, kalman_gain
from .qp import MpcQp
from .run import run_mpc_program
from .settings import CODEGEN_SOLVERS, QP_SOLVERS, MpcSettings

__all__ = [
    "CODEGEN_SOLVERS",
    "QP_SOLVERS",
    "DisturbanceKalmanFilter",
    "MpcController",
    "MpcQp",
    "MpcSettings",
    "Preview",
    "kalman_gain",
    "run_mpc_program",
    "sequencer_preview",
    "solve_time_stats",
]

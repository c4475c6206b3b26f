"""Model predictive control of a Hammerstein thermal model (QP in q, offset-free, with preview)."""

from .controller import MpcController, Preview, sequencer_preview, solve_time_stats
from .estimator import DisturbanceKalmanFilter, kalman_gain
from .qp import MpcQp
from .run import record_solve_stats, run_mpc_program, run_mpc_session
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
    "record_solve_stats",
    "run_mpc_program",
    "run_mpc_session",
    "sequencer_preview",
    "solve_time_stats",
]

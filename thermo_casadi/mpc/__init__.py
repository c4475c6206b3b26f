"""Model predictive control of a Hammerstein thermal model (QP in q, offset-free, with preview).

Running it on a PCR program (preview from the sequencer, solve-time
statistics in ``metrics.json``) is the PCR layer's job:
:func:`thermo_casadi.pcr.mpc_run.run_mpc_program`, or ``Session.run``.
"""

from .controller import MpcController, Preview, solve_time_stats
from .estimator import DisturbanceKalmanFilter, kalman_gain
from .qp import MpcQp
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
    "solve_time_stats",
]

"""Settings of the model predictive controller, checked in one place."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..deprecation import renamed_fields
from ..errors import ConfigError

#: DC gain (C per unit of the model input q) of paper model 4, the model the default weights were
#: tuned on. The input weights are scaled by ``(K / WEIGHT_REFERENCE_GAIN)^2`` for a model of DC gain
#: ``K``: a move that shifts the steady-state temperature by 1 C costs the same whatever q's unit is
#: (V, V^2 or, for ``input: power``, mW -- where q is ~10x larger per C than v^2 on model 4).
WEIGHT_REFERENCE_GAIN = 7.957295
#: CasADi conic plugins the controller accepts (all ship with the PyPI wheel 3.8).
QP_SOLVERS: tuple[str, ...] = ("daqp", "qrqp", "osqp", "highs", "proxqp")
#: Plugins whose solver the generated C can contain (qrqp inline; daqp via the wheel's libdaqp).
CODEGEN_SOLVERS: tuple[str, ...] = ("daqp", "qrqp")


@renamed_fields({"v_max": "v_max_v"})
@dataclass(frozen=True)
class MpcSettings:
    """Tuning of :class:`~thermo_casadi.mpc.controller.MpcController`.

    Attributes
    ----------
    v_max_v
        Heater limit in V; the QP bounds ``0 <= q <= q(v_max_v)`` (``v_max=`` is its
        deprecated spelling).
    horizon
        Prediction horizon in samples (one free ``q`` per sample).
    weight_move
        Weight of ``(q_k - q_{k-1})^2`` relative to a squared error of 1 C^2, for a model
        with paper model 4's DC gain; scaled by ``(K / WEIGHT_REFERENCE_GAIN)^2`` for a
        model of DC gain ``K`` (so it means the same in any input unit).
    weight_tail_input
        Input weight ``rho_t`` of the infinite tail behind the horizon
        (terminal cost from the control Riccati equation), per q^2, scaled likewise.
    hold_tol_c
        Soft band around the current target for predicted samples *before*
        the next previewed target change: the transition may start early
        only as far as it keeps the current hold within this band.
    overshoot_tol_c
        Soft limit on going past the target in the direction of the step.
    noise_c
        Standard deviation of the temperature measurement noise, C (the
        Kalman filter's ``R = noise_c^2``).
    disturbance
        Disturbance state of the Kalman filter: ``gain`` (a heater gain
        error ``theta``, the default) or ``input`` (an additive ``d`` on q).
    disturbance_rate
        Expected drift of the disturbance per second -- fraction of gain per s
        (``gain``) or C/s of output (``input``): sets its random walk (larger:
        faster offset removal, more measurement noise in the heater).
    state_noise_c
        Per-sample process noise on the model states, C (unmodelled dynamics).
    solver
        CasADi conic plugin: one of :data:`QP_SOLVERS`.
    codegen
        Generate C for the whole MPC step (``daqp`` or ``qrqp``), compile it
        and call it through ctypes; falls back to CasADi, announced, if no compiler.
    """

    v_max_v: float = 3.5
    horizon: int = 50
    weight_move: float = 1e-3
    weight_tail_input: float = 1e-2
    hold_tol_c: float = 0.01
    overshoot_tol_c: float = 0.05
    noise_c: float = 0.02
    disturbance: str = "gain"
    disturbance_rate: float = 0.01
    state_noise_c: float = 0.0005
    solver: str = "daqp"
    codegen: bool = False

    def __post_init__(self) -> None:
        for key in (
            "v_max_v",
            "weight_tail_input",
            "hold_tol_c",
            "overshoot_tol_c",
            "noise_c",
            "disturbance_rate",
            "state_noise_c",
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"mpc.{key} = {value!r}: expected a finite number")
            if value <= 0:
                raise ConfigError(f"mpc.{key} = {value!r}: expected a number > 0")
        if isinstance(self.weight_move, bool) or not (
            isinstance(self.weight_move, int | float) and self.weight_move >= 0
        ):
            raise ConfigError(f"mpc.weight_move = {self.weight_move!r}: expected a number >= 0")
        if (
            isinstance(self.horizon, bool)
            or not isinstance(self.horizon, int)
            or not 2 <= self.horizon <= 400
        ):
            raise ConfigError(f"mpc.horizon = {self.horizon!r}: expected an integer from 2 to 400 samples")
        if self.disturbance not in ("gain", "input"):
            raise ConfigError(f"mpc.disturbance = {self.disturbance!r}: expected gain or input")
        if self.solver not in QP_SOLVERS:
            raise ConfigError(f"mpc.solver = {self.solver!r}: expected one of {', '.join(QP_SOLVERS)}")
        if self.codegen and self.solver not in CODEGEN_SOLVERS:
            raise ConfigError(
                f"mpc.codegen = true with solver {self.solver!r}: C generation is supported for "
                f"{', '.join(CODEGEN_SOLVERS)}"
            )

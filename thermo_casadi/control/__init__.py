"""Control: the linearizing PI law, baselines, closed-loop simulation, ITSE tuning, C code."""

from .closedloop import (
    ClosedLoopResult,
    StepMetrics,
    plant_steady_state,
    setpoint_steps,
    simulate_closed_loop,
    step_metrics,
)
from .law import (
    DIAGNOSTIC_NAMES,
    STATE_NAMES,
    Controller,
    ControllerOptions,
    Gains,
    build_controller,
    linear_pi_on_v,
    linearizing_pi,
)

__all__ = [
    "DIAGNOSTIC_NAMES",
    "STATE_NAMES",
    "ClosedLoopResult",
    "Controller",
    "ControllerOptions",
    "Gains",
    "StepMetrics",
    "build_controller",
    "linear_pi_on_v",
    "linearizing_pi",
    "plant_steady_state",
    "setpoint_steps",
    "simulate_closed_loop",
    "step_metrics",
]

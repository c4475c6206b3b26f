"""Control: the linearizing PI law, baselines, closed-loop simulation, ITSE tuning, C code."""

from .closedloop import (
    ClosedLoopResult,
    StepMetrics,
    plant_steady_state,
    setpoint_steps,
    simulate_closed_loop,
    step_metrics,
)
from .codegen import (
    CompiledController,
    FunctionController,
    build_and_load,
    compiled_or_fallback,
    load_controller,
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
from .margins import LoopMargins, loop_margins
from .tuning import TuneOptions, TuneResult, tune_itse

__all__ = [
    "DIAGNOSTIC_NAMES",
    "STATE_NAMES",
    "ClosedLoopResult",
    "CompiledController",
    "Controller",
    "ControllerOptions",
    "FunctionController",
    "Gains",
    "LoopMargins",
    "StepMetrics",
    "TuneOptions",
    "TuneResult",
    "build_and_load",
    "build_controller",
    "compiled_or_fallback",
    "linear_pi_on_v",
    "linearizing_pi",
    "load_controller",
    "loop_margins",
    "plant_steady_state",
    "setpoint_steps",
    "simulate_closed_loop",
    "step_metrics",
    "tune_itse",
]

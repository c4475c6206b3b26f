"""Control: the linearizing PI law, baselines, closed-loop simulation, ITSE tuning, C code.

Vocabulary (see :mod:`thermo_casadi.interfaces`): :class:`ControlLaw` is the
symbolic law, :class:`CompiledLaw` its runnable backend (:class:`CtypesLaw`
or :class:`FunctionLaw`); what the loop steps is a controller
(:class:`~thermo_casadi.runtime.controllers.PiController`).
"""

from ..deprecation import alias_getattr
from .closedloop import (
    ClosedLoopResult,
    StepMetrics,
    plant_steady_state,
    setpoint_steps,
    simulate_closed_loop,
    step_metrics,
)
from .codegen import (
    CompiledLaw,
    CtypesLaw,
    FunctionLaw,
    build_and_load,
    compiled_or_fallback,
    load_controller,
)
from .law import (
    DIAGNOSTIC_NAMES,
    STATE_NAMES,
    ControlLaw,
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
    "CompiledLaw",
    "ControlLaw",
    "ControllerOptions",
    "CtypesLaw",
    "FunctionLaw",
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

__getattr__ = alias_getattr(
    __name__,
    {
        "Controller": ("thermo_casadi.control.ControlLaw", lambda: ControlLaw),
        "CompiledController": ("thermo_casadi.control.CtypesLaw", lambda: CtypesLaw),
        "FunctionController": ("thermo_casadi.control.FunctionLaw", lambda: FunctionLaw),
    },
)

"""The choices the parsers offer, spelt out here so ``--help`` imports nothing heavy.

Building the parser must not load CasADi, numpy or matplotlib (``thermo-casadi
--help`` and ``COMMAND --help`` answer at once; see ``docs/architecture.md``).
The real lists live next to the code that uses them (``control.law.KINDS``,
``runtime.loop.FAN_POLICIES`` ...); ``tests/test_cli_startup.py`` checks that
each copy here equals its source, so they cannot drift apart.
"""

from __future__ import annotations

#: ``--clock`` (``board.clock.CLOCKS``) and its default everywhere but the GUI.
CLOCKS: tuple[str, ...] = ("lockstep", "realtime")
DEFAULT_CLOCK = "lockstep"
#: ``run --controller NAME`` (``runtime.prepare.CONTROLLERS``): the PI presets and the MPC.
CONTROLLERS: tuple[str, ...] = ("default", "paper", "paper_no_antiwindup", "linear_pi", "mpc")
#: ``codegen --controller`` (``control.presets.CONTROLLER_NAMES``): the PI presets.
PI_PRESETS: tuple[str, ...] = CONTROLLERS[:-1]
#: ``run --fan`` (``runtime.loop.FAN_POLICIES``).
FAN_POLICIES: tuple[str, ...] = ("always_on", "cooling", "off")
#: ``codegen --kind`` / ``--anti-windup`` / ``--parameters`` (``control.law``).
KINDS: tuple[str, ...] = ("linearizing", "linear_v", "model_following")
ANTI_WINDUPS: tuple[str, ...] = ("conditional", "back_calculation", "none")
PARAMETER_MODES: tuple[str, ...] = ("passed", "baked")
#: ``tune --discretisation`` (``control.pi.DISCRETISATIONS``) and ``--solver`` (``control.tuning.SOLVERS``).
DISCRETISATIONS: tuple[str, ...] = ("before", "after")
TUNE_SOLVERS: tuple[str, ...] = ("lm", "ipopt")
#: ``identify --solver`` (``identify.fit.SOLVERS``) and ``--initial-state`` (``identify.functions``).
IDENTIFY_SOLVERS: tuple[str, ...] = ("lm", "gn", "ipopt")
INITIAL_STATES: tuple[str, ...] = ("zero", "steady", "estimate")
#: ``identify --resample`` (``identify.search_run.RESAMPLE_CHOICES``).
RESAMPLE_CHOICES: tuple[str, ...] = ("auto", "none", "linear", "zoh")

#: ``run --max-c`` (``runtime.safety``): the host trip limit's ceiling and its default, in C.
MAX_HOST_LIMIT_C = 160.0
DEFAULT_HOST_LIMIT_C = 105.0
#: ``robustness --scheduler`` default: the environment variable (``robustness.execute.SCHEDULER_ENV``).
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"

#: (name here, module, name there): what the drift test compares.
SOURCES: tuple[tuple[str, str, str], ...] = (
    ("CLOCKS", "thermo_casadi.board.clock", "CLOCKS"),
    ("MAX_HOST_LIMIT_C", "thermo_casadi.runtime.safety", "MAX_HOST_LIMIT_C"),
    ("DEFAULT_HOST_LIMIT_C", "thermo_casadi.runtime.safety", "DEFAULT_MAX_TEMPERATURE_C"),
    ("DEFAULT_CLOCK", "thermo_casadi.board.clock", "DEFAULT_CLOCK"),
    ("CONTROLLERS", "thermo_casadi.runtime.prepare", "CONTROLLERS"),
    ("PI_PRESETS", "thermo_casadi.control.presets", "CONTROLLER_NAMES"),
    ("FAN_POLICIES", "thermo_casadi.runtime.loop", "FAN_POLICIES"),
    ("KINDS", "thermo_casadi.control.law", "KINDS"),
    ("ANTI_WINDUPS", "thermo_casadi.control.law", "ANTI_WINDUPS"),
    ("PARAMETER_MODES", "thermo_casadi.control.law", "PARAMETER_MODES"),
    ("DISCRETISATIONS", "thermo_casadi.control.pi", "DISCRETISATIONS"),
    ("TUNE_SOLVERS", "thermo_casadi.control.tuning", "SOLVERS"),
    ("IDENTIFY_SOLVERS", "thermo_casadi.identify.fit", "SOLVERS"),
    ("INITIAL_STATES", "thermo_casadi.identify.functions", "INITIAL_STATES"),
    ("RESAMPLE_CHOICES", "thermo_casadi.identify.search_run", "RESAMPLE_CHOICES"),
    ("SCHEDULER_ENV", "thermo_casadi.robustness.execute", "SCHEDULER_ENV"),
)

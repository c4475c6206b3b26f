"""PCR programs: the YAML format, validation, flattening and a run-time estimate.

A program is a list of stages run in order. A stage is either a hold stage
(``cycles: 1``, the default) or a cycling stage (``cycles: N``); each has
steps with a temperature and a hold time. The format follows what users of
open-source cyclers (OpenPCR, Chai Open qPCR) expect, adapted to a chip with
no lid (see ``docs/pcr.md``)::

    name: standard 3-step
    hold_band_c: 0.5            # the hold timer starts inside +-band of the target
    limits: {min_c: 20, max_c: 100, max_temperature_c: 105}   # set points; host trip
    stages:
      - name: initial denaturation
        steps: [{name: denature, temperature_c: 95, hold_s: 120}]
      - name: cycling
        cycles: 30
        steps:
          - {name: denature, temperature_c: 95, hold_s: 10}
          - {name: anneal, temperature_c: 55, hold_s: 15,
             touchdown: {delta_c: -0.5, start_cycle: 2, cycles: 10}}
          - {name: extend, temperature_c: 72, hold_s: 20}
      - name: final
        steps:
          - {name: final extension, temperature_c: 72, hold_s: 60}
          - {name: final hold, temperature_c: 30, hold_s: 0}   # 0 on the last step: until stopped
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import ConfigReader
from ..errors import ConfigError
from ..runtime.safety import SAFETY_KEYS, SafetyLimits

PROGRAM_KEYS = ("name", "description", "hold_band_c", "limits", "spec", "stages")
#: ``limits:``: the set-point range, and the host interlocks (see :mod:`thermo_casadi.runtime.safety`).
LIMIT_KEYS = ("min_c", "max_c", *SAFETY_KEYS)
#: What a run must meet (``thermo-casadi robustness`` judges chips by it; see docs/robustness.md).
SPEC_KEYS = ("max_overshoot_c", "max_hold_error_c", "hold_after_s")
STAGE_KEYS = ("name", "cycles", "steps")
STEP_KEYS = ("name", "temperature_c", "hold_s", "ramp_c_per_s", "touchdown", "pause")
TOUCHDOWN_KEYS = ("delta_c", "delta_s", "start_cycle", "cycles")
PAUSE_KEYS = ("message", "resume_after_s")

#: Default safe range of a chip with passive cooling and no lid.
DEFAULT_MIN_C = 20.0
DEFAULT_MAX_C = 100.0


@dataclass(frozen=True)
class Touchdown:
    """Per-cycle increments of a step's temperature and hold time.

    Cycles before ``start_cycle`` (1-based, default 2) use the step's own
    values; cycle ``c >= start_cycle`` adds ``(c - start_cycle + 1)`` times
    ``delta_c`` / ``delta_s``, for at most ``cycles`` increments; later cycles
    keep the last value (the usual touchdown: anneal 0.5 C lower each cycle
    for 10 cycles, then stay).
    """

    delta_c: float = 0.0
    delta_s: float = 0.0
    start_cycle: int = 2
    cycles: int | None = None

    def increments(self, cycle: int) -> int:
        """How many increments apply in ``cycle`` (1-based)."""
        k = cycle - self.start_cycle + 1
        if k <= 0:
            return 0
        return k if self.cycles is None else min(k, self.cycles)


@dataclass(frozen=True)
class Pause:
    """Hold the current temperature until the user resumes (or ``resume_after_s``)."""

    message: str = "paused"
    resume_after_s: float | None = None


@dataclass(frozen=True)
class Step:
    """One step of a stage: go to ``temperature_c``, hold ``hold_s`` seconds.

    ``hold_s == 0`` on the program's last step means hold until stopped. A step
    with ``pause`` set holds the previous temperature until resumed.
    """

    name: str
    temperature_c: float | None
    hold_s: float
    ramp_c_per_s: float | None = None
    touchdown: Touchdown | None = None
    pause: Pause | None = None


@dataclass(frozen=True)
class Stage:
    """A hold stage (``cycles == 1``) or a cycling stage."""

    name: str
    cycles: int
    steps: tuple[Step, ...]


@dataclass(frozen=True)
class FlatStep:
    """One step as it will run: cycle and touchdown already applied."""

    index: int
    stage_index: int
    stage_name: str
    cycle: int
    cycles: int
    step_index: int
    name: str
    temperature_c: float
    hold_s: float
    ramp_c_per_s: float | None
    pause: Pause | None
    final_hold: bool

    @property
    def label(self) -> str:
        """``stage [cycle k/N] step`` for progress displays."""
        cyc = f" {self.cycle}/{self.cycles}" if self.cycles > 1 else ""
        return f"{self.stage_name}{cyc}: {self.name}"


@dataclass(frozen=True)
class Program:
    """A validated PCR program. Build it with :func:`load_program` or :func:`program_from_dict`."""

    name: str
    stages: tuple[Stage, ...]
    hold_band_c: float = 0.5
    min_c: float = DEFAULT_MIN_C
    max_c: float = DEFAULT_MAX_C
    description: str = ""
    source: str | None = None
    spec: tuple[tuple[str, float], ...] = ()  # (key, value) of SPEC_KEYS given in the file
    safety: SafetyLimits = field(default_factory=SafetyLimits)

    def check_against(self, safety: SafetyLimits, option: str | None = None) -> None:
        """Refuse a step whose target is not below the host's trip limit by at least the hold band.

        Called before the board is opened, so a program that would trip at
        run time never switches the heater on.

        Parameters
        ----------
        safety
            The host limits the run will use.
        option
            The command-line option that set ``max_temperature_c`` (for the
            message), or ``None`` if it came from the program or the default.

        Raises
        ------
        ConfigError
            Naming the file, the step, its target and the limit.
        """
        trip = safety.max_temperature_c
        for step in self.flatten():
            if step.temperature_c + self.hold_band_c >= trip:
                from_program = self.safety != SafetyLimits() and self.safety.max_temperature_c == trip
                origin = option or ("limits.max_temperature_c" if from_program else "the host default")
                raise ConfigError(
                    f"{self.source or self.name}: step {step.name!r} (stage {step.stage_name!r}) "
                    f"temperature_c = {step.temperature_c:g}: expected below the host trip limit "
                    f"{trip:g} C ({origin}) by at least hold_band_c = {self.hold_band_c:g} C; "
                    "raise limits.max_temperature_c or run --max-c if the chip allows it"
                )

    def flatten(self) -> list[FlatStep]:
        """The step sequence with cycles unrolled and touchdown applied."""
        flat: list[FlatStep] = []
        last_temp: float | None = None
        total = sum(s.cycles * len(s.steps) for s in self.stages)
        for si, stage in enumerate(self.stages):
            for cycle in range(1, stage.cycles + 1):
                for ki, step in enumerate(stage.steps):
                    temp, hold = step.temperature_c, step.hold_s
                    if step.touchdown is not None and temp is not None:
                        k = step.touchdown.increments(cycle)
                        temp += k * step.touchdown.delta_c
                        hold += k * step.touchdown.delta_s
                    if temp is None:  # a pause holds where we are
                        temp = last_temp if last_temp is not None else self.min_c
                    last_temp = temp
                    is_last = len(flat) == total - 1
                    flat.append(
                        FlatStep(
                            index=len(flat),
                            stage_index=si,
                            stage_name=stage.name,
                            cycle=cycle,
                            cycles=stage.cycles,
                            step_index=ki,
                            name=step.name,
                            temperature_c=float(temp),
                            hold_s=float(hold),
                            ramp_c_per_s=step.ramp_c_per_s,
                            pause=step.pause,
                            final_hold=is_last and hold == 0 and step.pause is None,
                        )
                    )
        return flat

    def estimate_duration_s(
        self,
        heating_c_per_s: float = 30.0,
        cooling_c_per_s: float = 20.0,
        settle_s: float = 1.0,
        start_c: float | None = None,
    ) -> float:
        """Estimated run time in s, excluding pauses and a final hold until stopped.

        Each transition takes ``|dT| / rate`` (the step's ramp if slower than
        the rate) plus ``settle_s`` to enter the hold band, then the hold.

        Parameters
        ----------
        heating_c_per_s, cooling_c_per_s
            Achievable heating and cooling rates (magnitudes, C/s). The
            defaults are what the paper's chip does; a commercial block
            cycler manages about 3 C/s both ways.
        settle_s
            Time to enter the hold band after the ramp.
        start_c
            Temperature at the start (default: the first step's, i.e. no
            initial transition).
        """
        if heating_c_per_s <= 0 or cooling_c_per_s <= 0:
            raise ValueError("heating and cooling rates must be positive magnitudes in C/s")
        total = 0.0
        flat = self.flatten()
        current = flat[0].temperature_c if start_c is None else float(start_c)
        for step in flat:
            delta = step.temperature_c - current
            if abs(delta) > 1e-9:
                rate = heating_c_per_s if delta > 0 else cooling_c_per_s
                if step.ramp_c_per_s is not None:
                    rate = min(rate, step.ramp_c_per_s)
                total += abs(delta) / rate + settle_s
            if not step.final_hold:
                total += step.hold_s
            current = step.temperature_c
        return total


def load_program(path: str | Path) -> Program:
    """Read and validate a PCR program YAML file.

    Raises
    ------
    ConfigError
        Naming the file, key and value of the first problem found.
    """
    reader = ConfigReader.from_file(path, "pcr")
    return _program(reader, default_name=Path(path).stem)


def program_from_dict(data: dict[str, Any], source: str | None = None) -> Program:
    """Validate a program given as a mapping (e.g. edited in the GUI)."""
    return _program(ConfigReader(data, source), default_name="program")


def program_to_dict(program: Program) -> dict[str, Any]:
    """The YAML mapping of a program (inverse of :func:`program_from_dict`)."""

    def step_dict(step: Step) -> dict[str, Any]:
        d: dict[str, Any] = {"name": step.name}
        if step.pause is not None:
            d["pause"] = {"message": step.pause.message}
            if step.pause.resume_after_s is not None:
                d["pause"]["resume_after_s"] = step.pause.resume_after_s
            return d
        d["temperature_c"] = step.temperature_c
        d["hold_s"] = step.hold_s
        if step.ramp_c_per_s is not None:
            d["ramp_c_per_s"] = step.ramp_c_per_s
        if step.touchdown is not None:
            td = step.touchdown
            d["touchdown"] = {"delta_c": td.delta_c, "delta_s": td.delta_s, "start_cycle": td.start_cycle}
            if td.cycles is not None:
                d["touchdown"]["cycles"] = td.cycles
        return d

    out = {
        "name": program.name,
        "description": program.description,
        "hold_band_c": program.hold_band_c,
        "limits": {"min_c": program.min_c, "max_c": program.max_c, **vars(program.safety)},
        "stages": [
            {"name": s.name, "cycles": s.cycles, "steps": [step_dict(k) for k in s.steps]}
            for s in program.stages
        ],
    }
    if program.spec:
        out["spec"] = dict(program.spec)
    return out


def _program(reader: ConfigReader, default_name: str) -> Program:
    reader.check_keys(PROGRAM_KEYS, required=("stages",))
    min_c, max_c = DEFAULT_MIN_C, DEFAULT_MAX_C
    if reader.has("limits"):
        limits = reader.section("limits")
        limits.check_keys(LIMIT_KEYS)
        min_c = limits.number("min_c", DEFAULT_MIN_C)
        max_c = limits.number("max_c", DEFAULT_MAX_C)
        if max_c <= min_c:
            raise limits.error("max_c", max_c, f"a number > min_c = {min_c:g}")
        safety = SafetyLimits.from_reader(limits, check_keys=False)
    else:
        safety = SafetyLimits()
    band = reader.number("hold_band_c", 0.5, minimum=0.0, exclusive_minimum=True)
    spec: tuple[tuple[str, float], ...] = ()
    if reader.has("spec"):
        section = reader.section("spec")
        section.check_keys(SPEC_KEYS)
        spec = tuple((k, section.number(k, minimum=0.0)) for k in SPEC_KEYS if section.has(k))
    raw_stages = reader.raw("stages")
    if not isinstance(raw_stages, list) or not raw_stages:
        raise reader.error("stages", raw_stages, "a non-empty list of stages")
    stages = []
    for i, raw in enumerate(raw_stages):
        if not isinstance(raw, dict):
            raise ConfigError(f"{reader.where(f'stages[{i}]')} = {raw!r}: expected a mapping with steps")
        stages.append(_stage(ConfigReader(raw, reader.source, f"stages[{i}]"), min_c, max_c, i))
    program = Program(
        name=reader.string("name", default_name),
        description=reader.string("description", ""),
        stages=tuple(stages),
        hold_band_c=band,
        min_c=min_c,
        max_c=max_c,
        source=reader.source,
        spec=spec,
        safety=safety,
    )
    _check_holds(program, reader)
    return program


def _stage(reader: ConfigReader, min_c: float, max_c: float, index: int) -> Stage:
    reader.check_keys(STAGE_KEYS, required=("steps",))
    cycles = reader.integer("cycles", 1, minimum=1)
    raw_steps = reader.raw("steps")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise reader.error("steps", raw_steps, "a non-empty list of steps")
    steps = []
    for k, raw in enumerate(raw_steps):
        if not isinstance(raw, dict):
            raise ConfigError(f"{reader.where(f'steps[{k}]')} = {raw!r}: expected a mapping")
        steps.append(_step(ConfigReader(raw, reader.source, f"{reader.prefix}.steps[{k}]"), min_c, max_c, k))
    return Stage(name=reader.string("name", f"stage {index + 1}"), cycles=cycles, steps=tuple(steps))


def _step(reader: ConfigReader, min_c: float, max_c: float, index: int) -> Step:
    reader.check_keys(STEP_KEYS)
    name = reader.string("name", f"step {index + 1}")
    if reader.has("pause"):
        for key in ("temperature_c", "hold_s", "ramp_c_per_s", "touchdown"):
            if reader.has(key):
                raise ConfigError(
                    f"{reader.where(key)}: a pause step holds the current temperature; "
                    f"remove '{key}' or the 'pause' key"
                )
        raw = reader.raw("pause")
        if isinstance(raw, str):
            return Step(name=name, temperature_c=None, hold_s=0.0, pause=Pause(message=raw))
        p = reader.section("pause")
        p.check_keys(PAUSE_KEYS)
        after = p.number("resume_after_s", None, minimum=0.0) if p.has("resume_after_s") else None
        return Step(
            name=name,
            temperature_c=None,
            hold_s=0.0,
            pause=Pause(message=p.string("message", "paused"), resume_after_s=after),
        )
    if not reader.has("temperature_c"):
        raise ConfigError(f"{reader.where('temperature_c')}: required key is missing (or use 'pause')")
    temp = reader.number("temperature_c")
    if not min_c <= temp <= max_c:
        raise ConfigError(
            f"{reader.where('temperature_c')} = {temp:g}: outside the chip's safe range "
            f"{min_c:g}..{max_c:g} C (set limits.min_c / limits.max_c if your chip allows it)"
        )
    hold = reader.number("hold_s", minimum=0.0)
    ramp = None
    if reader.has("ramp_c_per_s"):
        ramp = reader.number("ramp_c_per_s", minimum=0.0, exclusive_minimum=True)
    touchdown = None
    if reader.has("touchdown"):
        td = reader.section("touchdown")
        td.check_keys(TOUCHDOWN_KEYS)
        touchdown = Touchdown(
            delta_c=td.number("delta_c", 0.0),
            delta_s=td.number("delta_s", 0.0),
            start_cycle=td.integer("start_cycle", 2, minimum=1),
            cycles=td.integer("cycles", minimum=1) if td.has("cycles") else None,
        )
    return Step(name=name, temperature_c=temp, hold_s=hold, ramp_c_per_s=ramp, touchdown=touchdown)


def _check_holds(program: Program, reader: ConfigReader) -> None:
    """Touchdown must stay in range and not make holds negative; 0 s holds only at the end."""
    flat = program.flatten()
    for step in flat:
        where = f"{reader.where('stages')}[{step.stage_index}].steps[{step.step_index}]"
        if not program.min_c <= step.temperature_c <= program.max_c:
            raise ConfigError(
                f"{where}: touchdown takes {step.name!r} to {step.temperature_c:g} C in cycle "
                f"{step.cycle}, outside the safe range {program.min_c:g}..{program.max_c:g} C"
            )
        if step.hold_s < 0:
            raise ConfigError(
                f"{where}: touchdown makes the hold of {step.name!r} {step.hold_s:g} s in cycle {step.cycle}"
            )

"""One controller on a spread of TCLab units: each unit drawn, emulated and run through a program.

TCLab units differ (heater power, convection, the sensor's contact, the
room): a **TCLab spread** is a spread YAML (:mod:`.spread`'s format) whose
``plant:`` is a ``kind: tclab`` plant file and whose parameters are that
file's numbers::

    plant: ../plants/tclab.yaml
    distribution: uniform
    parameters:
      alpha1_w_per_pct: {relative: 0.15}
      u_w_per_m2k: {relative: 0.2}
      tau_sensor_s: {relative: 0.3}
      ambient_c: {absolute: 3.0}

Each unit is the base plant with its draws (and its own noise seed,
:func:`.spread.chip_seed`), emulated in lock-step (``tclabsim://``), and
runs the program with the law in :func:`.tclab_loop.run_program`, one
unit after the other (a unit's 40 min of plant time take a few seconds).
A unit is **in spec** when every step settled into its band for good, the
worst overshoot is at most ``spec.max_overshoot_c`` and ``|T1 - target|``
from ``spec.hold_after_s`` after each hold started (T1 first inside the
band; not after the step started, as on a chip) is at most
``spec.max_hold_error_c``. Each unit's law takes the room from T1 read at
rest before the first command (``run_program(ambient_from_rest=True)``):
the model's identified 23.3 C would make a unit in a 26 C room overshoot
its first step. Draws the plant file refuses (a negative mass,
an emissivity above 1) are counted and not run.

``thermo-casadi robustness --spread FILE`` comes here when FILE's plant is
a TCLab's (:func:`is_tclab_spread`); docs/tclab.md shows a run.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..board.tclab_board import open_tclab
from ..board.tclab_plant import KIND, TCLAB_KEYS, TCLabParams, params_from_reader
from ..config import ConfigReader
from ..control.gainsfile import read_gains_json
from ..control.law import ControlLaw
from ..control.presets import CONTROLLER_NAMES, law_from_gains
from ..errors import ConfigError
from ..packaged import config_root
from ..pcr.program import Program, load_program
from ..safepath import write_atomic
from ..serialize import write_json
from .evaluate import Spec, parse_spec
from .spread import DISTRIBUTIONS, SPREAD_KEYS, Spread, chip_seed, read_spreads
from .tclab_loop import HEATER_MAX_PCT, run_program

#: Plant numbers a TCLab spread may vary (the plant file's numeric keys).
TCLAB_SPREAD_PARAMETERS = tuple(
    k for k in TCLAB_KEYS if k not in ("name", "seed", "dt_s", "firmware", "boot_s", "pwm_ref1", "pwm_ref2")
)
#: What a TCLab study runs when the command line names nothing else (shipped names).
DEFAULT_PROGRAM = "tclab_30_50_40"
DEFAULT_GAINS = ("tune", "tclab_gains.json")


@dataclass(frozen=True)
class TCLabSpread:
    """A base TCLab and the parameters that spread around it.

    Parameters
    ----------
    base
        The nominal unit (its plant file).
    spreads
        One entry per spread parameter.
    source
        Where it was read from.
    """

    base: TCLabParams
    spreads: tuple[Spread, ...]
    source: str = ""


def _plant_path(reader: ConfigReader) -> Path | None:
    return reader.path("plant", kind="plants") if reader.has("plant") else None


def is_tclab_spread(path: str | Path) -> bool:
    """Whether the spread file's ``plant:`` is a ``kind: tclab`` plant file (a malformed file: ``False``)."""
    try:
        plant = _plant_path(ConfigReader.from_file(path, "robustness"))
        if plant is None or not plant.is_file():
            return False
        return (yaml.safe_load(plant.read_text(encoding="utf-8")) or {}).get("kind") == KIND
    except (ConfigError, OSError, yaml.YAMLError, AttributeError):
        return False


def load_tclab_spread(path: str | Path) -> TCLabSpread:
    """Read a TCLab spread YAML (strict: keys, parameter names and sizes checked).

    Raises
    ------
    ConfigError
        Naming the file, the key and the value (an unknown parameter lists the allowed ones).
    """
    reader = ConfigReader.from_file(path, "robustness")
    reader.check_keys(SPREAD_KEYS, required=("plant",))
    plant = _plant_path(reader)
    assert plant is not None  # required above
    base = params_from_reader(ConfigReader.from_file(plant, "plants"), name=plant.stem)
    default = reader.choice("distribution", DISTRIBUTIONS, "uniform")
    # a relative spread of 1 or more could take a mass or a time constant to zero: the plant file refuses it
    spreads = read_spreads(reader, TCLAB_SPREAD_PARAMETERS, default, factors=())
    return TCLabSpread(base, spreads, str(reader.source or ""))


def draw_units(spread: TCLabSpread, n: int, seed: int) -> tuple[list[TCLabParams], list[dict[str, Any]]]:
    """``n`` units drawn from ``spread`` (seeded): the admitted units and the refused draws.

    Returns
    -------
    tuple
        ``(units, rejected)``: each unit is the base with its draws and noise seed
        ``chip_seed(seed, i)``; each rejected row names its index and the plant file's complaint.
    """
    rng = np.random.default_rng(seed)
    draws = {s.name: s.draw(rng, n) for s in spread.spreads}
    units, rejected = [], []
    for i in range(n):
        values = spread.base.to_dict()
        for s in spread.spreads:
            values[s.name] = s.apply(values[s.name], float(draws[s.name][i]))
        values["seed"] = chip_seed(seed, i)
        values["name"] = f"unit{i}"
        try:
            units.append(
                params_from_reader(ConfigReader(values, source=spread.source or None), name=f"unit{i}")
            )
        except ConfigError as exc:
            rejected.append({"index": i, "reason": str(exc)})
    return units, rejected


def unit_figures(
    params: TCLabParams, law: ControlLaw, program: Program, spec: Spec, *, ambient_from_rest: bool = True
) -> dict[str, Any]:
    """Run ``program`` on one emulated unit and judge it.

    Parameters
    ----------
    params
        The unit (emulated in lock-step).
    law
        The controller law.
    program
        The set points and holds.
    spec
        What the unit must meet (see the module docstring).
    ambient_from_rest
        The law's room is the unit's T1 at rest before heating (default), not the model's.

    Returns
    -------
    dict
        JSON-ready: the unit's numbers, ``settled``, ``overshoot_c``, ``hold_error_c``,
        ``in_spec`` and one row per step.
    """
    with open_tclab("tclabsim://?boot_s=0", boot_wait_s=0.0, plant=params.replace(boot_s=0.0)) as lab:
        run = run_program(lab, law, program, ambient_from_rest=ambient_from_rest)
    steps = [
        {
            "to_c": s["to_c"],
            "settle_s": s["settle_s"],
            "overshoot_c": round(s["overshoot_c"], 3),
            "hold_error_c": None
            if s["hold"]["max_abs_error_c"] is None
            else round(s["hold"]["max_abs_error_c"], 3),
        }
        for s in run.steps
    ]
    hold = run.late_error_c(spec.hold_after_s)
    in_spec = (
        run.all_settled and run.worst_overshoot_c <= spec.max_overshoot_c and hold <= spec.max_hold_error_c
    )
    return {
        "parameters": {s: getattr(params, s) for s in TCLAB_SPREAD_PARAMETERS},
        "seed": params.seed,
        "settled": run.all_settled,
        "overshoot_c": round(run.worst_overshoot_c, 3),
        "hold_error_c": round(hold, 3),
        "in_spec": bool(in_spec),
        "steps": steps,
    }


def resolve_tclab_law(text: str | None, model_path: Path | None = None) -> tuple[ControlLaw, str]:
    """``NAME``, ``gains.json`` or ``NAME:gains.json`` (default ``default`` with the shipped TCLab gains).

    Raises
    ------
    ConfigError
        An unknown preset, or gains without a model (and no ``--model``).
    """
    text = text or "default"
    name, sep, path = text.partition(":")
    if not sep:  # one word: a preset, or a gains file for the default preset
        name, path = (text, "") if text in CONTROLLER_NAMES else ("default", text)
    if name not in CONTROLLER_NAMES:
        raise ConfigError(
            f"--controller {text!r}: preset {name!r}; expected one of {', '.join(CONTROLLER_NAMES)}"
        )
    gains_path = Path(path) if path else config_root().joinpath(*DEFAULT_GAINS)
    gains, model = read_gains_json(gains_path)
    if model_path is not None:
        from ..model import load_model

        model = load_model(model_path)
    if model is None:
        raise ConfigError(f"{gains_path}: no model in the gains file; give --model MODEL.yaml")
    return law_from_gains(name, model, gains, HEATER_MAX_PCT), f"{name}:{gains_path}"


def run_tclab_study(args: argparse.Namespace) -> int:
    """``robustness --spread TCLAB_SPREAD``: run every unit; write ``robustness.json`` and ``summary.txt``."""
    spread = load_tclab_spread(args.spread)
    program = load_program(args.program or DEFAULT_PROGRAM)
    spec = parse_spec(args.spec, Spec(**dict(program.spec)))
    law, label = resolve_tclab_law(args.controller, args.model)
    units, rejected = draw_units(spread, args.samples, args.seed)
    rows = []
    lines = [
        f"robustness: {len(units)} TCLab units of {spread.source} ({len(rejected)} draws refused), "
        f"program {program.name}, controller {label}; in spec: settled, overshoot <= "
        f"{spec.max_overshoot_c:g} C, hold error <= {spec.max_hold_error_c:g} C from "
        f"{spec.hold_after_s:g} s into each hold",
        "unit  alpha1 W/%  U W/m2K  tau_s s  ambient C   overshoot C  hold error C  in spec",
    ]
    for i, unit in enumerate(units):
        row = unit_figures(unit, law, program, spec)
        row["unit"] = unit.name
        rows.append(row)
        numbers = f"{unit.alpha1_w_per_pct:10.4f}  {unit.u_w_per_m2k:7.2f}  {unit.tau_sensor_s:7.1f}"
        lines.append(
            f"{unit.name:5s} {numbers}  {unit.ambient_c:9.2f}   {row['overshoot_c']:11.3f}  "
            f"{row['hold_error_c']:12.3f}  {'yes' if row['in_spec'] else 'NO'}"
        )
        if not args.json:
            print(lines[-1] if i else "\n".join(lines), flush=True)
    fraction = sum(r["in_spec"] for r in rows) / len(rows) if rows else math.nan
    lines.append(f"in spec: {sum(r['in_spec'] for r in rows)} of {len(rows)} ({100 * fraction:.0f} %)")
    summary = {
        "kind": "tclab",
        "spread": spread.source,
        "program": program.name,
        "controller": label,
        "spec": asdict(spec),
        "samples": args.samples,
        "seed": args.seed,
        "fraction_in_spec": fraction,
        "units": rows,
        "rejected": rejected,
    }
    out: Path = args.out
    write_json(out / "robustness.json", summary)
    write_atomic(out / "summary.txt", "\n".join(lines) + "\n")
    if args.json:
        print(json.dumps({k: summary[k] for k in ("fraction_in_spec", "samples", "seed", "controller")}))
    else:
        print(lines[-1])
        print(f"wrote {out / 'robustness.json'}, {out / 'summary.txt'}")
    return 0

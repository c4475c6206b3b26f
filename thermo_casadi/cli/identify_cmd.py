"""``thermo-casadi identify``: fit Hammerstein structures to datasets (a YAML job or flags)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import ConfigReader
from ..dataset import read_dataset
from ..errors import ConfigError
from ..identify.fit import SOLVERS
from ..identify.functions import INITIAL_STATES
from ..identify.job import Job, ModelSpec, Selection, load_job, parse_ambient, run_job
from ..model import structure_from_reader
from . import values


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``identify`` command."""
    p = sub.add_parser(
        "identify",
        help="identify Hammerstein models from datasets (prediction-error method)",
        description="Fit one or more Hammerstein structures to logged data by the output-error "
        "prediction-error method (Levenberg-Marquardt or IPOPT), print a Table-1-style comparison "
        "and write result.json, model YAMLs and plots. Give a job YAML, or --data and --structure.",
    )
    p.add_argument("job", nargs="?", type=Path, help="identification job YAML (see docs/identification.md)")
    p.add_argument("--data", nargs="+", type=Path, metavar="CSV", help="estimation dataset(s), without a job")
    p.add_argument(
        "--validation", nargs="+", type=Path, metavar="CSV", default=[], help="held-out dataset(s)"
    )
    p.add_argument(
        "--structure",
        action="append",
        metavar="SPEC",
        help="structure to fit, e.g. n=2,m=2,input=v2[,zero=true][,name=m4]; repeat for several "
        "(default: n=2,m=2,input=v2)",
    )
    p.add_argument("--solver", choices=SOLVERS, help="lm (default), gn or ipopt")
    p.add_argument("--initial-state", choices=INITIAL_STATES, help="zero, steady (default) or estimate")
    p.add_argument("--ambient", metavar="C|estimate", help="fixed baseline in C, or 'estimate' (default)")
    p.add_argument("--out", type=values.folder, help="output folder (default: out/identify/<job name>)")
    p.add_argument("--jit", action="store_true", help="compile the simulation to C (pays only for many fits)")
    p.add_argument("--verbose", action="store_true", help="print each solver's iteration log")
    p.set_defaults(func=_run)


def parse_structure(text: str, index: int = 0) -> ModelSpec:
    """``"n=2,m=2,input=v2,zero=true,name=m4"`` -> :class:`ModelSpec`.

    Raises
    ------
    ConfigError
        On an unknown key or a bad value (named as ``--structure``).
    """
    values: dict[str, object] = {}
    for part in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in part:
            raise ConfigError(f"--structure {text!r}: {part!r} is not key=value (e.g. n=2,m=2,input=v2)")
        key, value = (s.strip() for s in part.split("=", 1))
        values[key] = _scalar(value)
    name = values.pop("name", None)
    reader = ConfigReader(values, None, f"--structure[{index}]")
    structure = structure_from_reader(reader)
    label = (
        str(name)
        if name is not None
        else f"n{structure.n}m{structure.m}{structure.input}" + ("" if structure.zero else "_nozero")
    )
    return ModelSpec(label, structure)


def _scalar(text: str) -> object:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        return text


def _job_from_args(args: argparse.Namespace) -> Job:
    from ..identify.fit import FitOptions

    if not args.data:
        raise ConfigError("give a job YAML file or --data CSV [CSV ...] (see thermo-casadi identify --help)")
    specs = tuple(parse_structure(s, i) for i, s in enumerate(args.structure or ["n=2,m=2,input=v2"]))
    return Job(
        name=args.data[0].stem,
        estimation=tuple(read_dataset(p) for p in args.data),
        validation=tuple(read_dataset(p) for p in args.validation),
        models=specs,
        options=FitOptions(),
        selection=Selection(),
    )


def _run(args: argparse.Namespace) -> int:
    if args.job is not None:
        if args.data or args.structure:
            raise ConfigError("give either a job file or --data/--structure, not both")
        job = load_job(args.job)
        if args.validation:
            job = _replace(job, validation=tuple(read_dataset(p) for p in args.validation))
    else:
        job = _job_from_args(args)
    changes = {}
    if args.solver:
        changes["solver"] = args.solver
    if args.jit:
        changes["jit"] = True
    if args.initial_state:
        changes["initial_state"] = args.initial_state
    if args.ambient is not None:
        value = args.ambient if args.ambient == "estimate" else _float(args.ambient)
        changes["ambient_c"] = parse_ambient(value, "--ambient")
    if changes:
        job = _replace(job, options=job.options.replace(**changes))
    result = run_job(job, args.out, verbose=args.verbose)
    print(
        f"identify: {job.name}: {len(result.results)} model(s), "
        f"{sum(len(d) for d in job.estimation)} estimation samples, solver {job.options.solver}"
    )
    print(result.table)
    for r in result.results:
        for w in r.warnings:
            print(f"warning: {r.name}: {w}")
    rule = job.selection
    print(
        f"selected: {result.selected} (rule '{rule.rule}'"
        + (f", within {rule.within_percent:g} % of the best" if rule.rule == "simplest" else "")
        + ")"
    )
    print(
        f"wrote {result.written['result']}, {len(result.written['models'])} model YAML(s), "
        f"{sum(len(v) if isinstance(v, list) else 1 for v in result.written['plots'].values())} plot(s) "
        f"in {Path(result.written['result']).parent}"
    )
    return 0


def _float(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def _replace(job: Job, **changes) -> Job:
    from dataclasses import replace

    return replace(job, **changes)

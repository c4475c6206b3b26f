"""``thermo-casadi identify``: fit Hammerstein structures to datasets (a YAML job or flags)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError
from .choices import IDENTIFY_SOLVERS, INITIAL_STATES, RESAMPLE_CHOICES

if TYPE_CHECKING:  # annotations only: the modules load when the command runs
    from ..identify.job import Job, ModelSpec
    from ..identify.network_job import NetworkModelSpec
from . import values


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``identify`` command."""
    p = sub.add_parser(
        "identify",
        help="identify Hammerstein models or the thermal network from datasets (prediction-error method)",
        description="Fit one or more Hammerstein structures (or the gray-box two-node thermal network) "
        "to logged data by the output-error prediction-error method (Levenberg-Marquardt or IPOPT), "
        "print a Table-1-style comparison "
        "and write result.json, model YAMLs and plots. Give a job YAML, or --data and --structure; "
        "--data alone searches the structures (n 1..4, 0..n-1 zeros, real or free poles, input v / v^2 "
        "/ power, m 1..2, the input dead time from the same row on) and selects on validation fit.",
    )
    p.add_argument(
        "job",
        nargs="?",
        type=Path,
        help="identification job YAML (see docs/identification.md)",
    )
    p.add_argument(
        "--data",
        nargs="+",
        type=Path,
        metavar="CSV",
        help="estimation dataset(s), without a job",
    )
    p.add_argument(
        "--validation",
        nargs="+",
        type=Path,
        metavar="CSV",
        default=[],
        help="held-out dataset(s)",
    )
    p.add_argument(
        "--structure",
        action="append",
        metavar="SPEC",
        help="structure to fit, e.g. n=2,m=2,input=v2[,zero=true][,delay=3][,name=m4], or the thermal "
        "network: network[,name=net][,free=C1_j_per_k+C2_j_per_k+...][,initial_state=zero|estimate]"
        "[,substeps=4][,PARAM=value to fix it]; repeat for several (without it: the automatic "
        "structure search)",
    )
    p.add_argument(
        "--split",
        type=float,
        metavar="FRACTION",
        help="search: estimate on the first FRACTION of each record, validate on the rest "
        "(default 0.5 when no --validation is given)",
    )
    p.add_argument(
        "--max-delay",
        type=int,
        metavar="SAMPLES",
        help="search: largest input dead time tried (default: from the step response, at least 10)",
    )
    p.add_argument(
        "--resample",
        choices=RESAMPLE_CHOICES,
        default="auto",
        help="uneven sampling: linear (output interpolated, input averaged per step), zoh (both held), "
        "none (refuse), auto (default: linear when a step deviates by more than 1 %%)",
    )
    p.add_argument(
        "--split-at-gaps",
        action="store_true",
        help="cut records at gaps of more than 3 steps",
    )
    p.add_argument(
        "--time-column",
        metavar="NAME",
        help="time column (s) of a foreign CSV (default t_s)",
    )
    p.add_argument("--input-column", metavar="NAME", help="heater input column (default voltage_v)")
    p.add_argument(
        "--output-column",
        metavar="NAME",
        help="measured output column (default temperature_c)",
    )
    p.add_argument(
        "--dt",
        type=float,
        metavar="S",
        help="sample time when the CSV has no time column",
    )
    p.add_argument(
        "--input-unit",
        metavar="UNIT",
        help="input unit in messages and plots (default V)",
    )
    p.add_argument(
        "--output-unit",
        metavar="UNIT",
        help="output unit in messages and plots (default C)",
    )
    p.add_argument("--no-plots", action="store_true", help="write no PNGs")
    p.add_argument(
        "--top",
        type=int,
        default=20,
        metavar="ROWS",
        help="search: table rows printed (20)",
    )
    p.add_argument("--solver", choices=IDENTIFY_SOLVERS, help="lm (default), gn or ipopt")
    p.add_argument(
        "--initial-state",
        choices=(*INITIAL_STATES, "auto"),
        help="zero, steady, estimate, or auto (default: steady when the record starts at rest, "
        "else estimate)",
    )
    p.add_argument(
        "--ambient",
        metavar="C|estimate",
        help="fixed baseline in C, or 'estimate' (default)",
    )
    p.add_argument("--out", type=values.folder, help="output folder (default: out/identify/<job name>)")
    p.add_argument(
        "--jit",
        action="store_true",
        help="compile the simulation to C (pays only for many fits)",
    )
    p.add_argument("--verbose", action="store_true", help="print each solver's iteration log")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the summary (selected model, table rows, refused structures, warnings, files) as "
        "JSON on stdout; the human text goes to stderr",
    )
    p.set_defaults(func=_run)


def parse_structure(text: str, index: int = 0) -> ModelSpec | NetworkModelSpec:
    """``"n=2,m=2,input=v2,zero=true,name=m4"`` -> :class:`ModelSpec`; ``"network,..."`` -> a network.

    See :func:`~thermo_casadi.identify.network_job.parse_network_flag` for the network's keys.

    Raises
    ------
    ConfigError
        On an unknown key or a bad value (named as ``--structure``).
    """
    from ..config import ConfigReader
    from ..identify.job import ModelSpec
    from ..model import structure_from_reader
    from ..safepath import plain_name

    if text.split(",", 1)[0].strip() == "network":
        from ..identify.network_job import parse_network_flag

        return parse_network_flag(text, index)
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
        plain_name(str(name), f"--structure[{index}] name")
        if name is not None
        else f"n{structure.n}m{structure.m}{structure.input}"
        + ("" if structure.zero else "_nozero")
        + (f"_d{structure.delay}" if structure.delay else "")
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


def _read(paths, args: argparse.Namespace) -> list:
    from ..identify.records import read_record

    units = {"input": args.input_unit, "output": args.output_unit}
    return [
        read_record(p, args.time_column, args.input_column, args.output_column, args.dt, units) for p in paths
    ]


def _prepared(args: argparse.Namespace) -> tuple[list, list]:
    """The --data and --validation records, read, split at gaps and resampled as asked."""
    from ..identify.data import check_records
    from ..identify.search_run import prepare_records

    raw_est, raw_val = _read(args.data, args), _read(args.validation, args)
    check_records(raw_est + raw_val)  # before anything is resampled, fitted or printed
    est = prepare_records(raw_est, args.resample, args.split_at_gaps)
    val = prepare_records(raw_val, args.resample, args.split_at_gaps)
    check_records(est.records + val.records)  # a piece cut at a gap can hold a constant input
    for note in est.notes + val.notes:
        print(f"sampling: {note}")
    return list(est.records), list(val.records)


def _initial_state(args: argparse.Namespace, records) -> str:
    from ..identify.records import starts_at_rest

    mode = args.initial_state or "auto"
    if mode != "auto":
        return mode
    return "steady" if all(starts_at_rest(d.temperature_c) for d in records) else "estimate"


def _not_steady(records) -> str:
    """Why ``auto`` estimates: the first record not in the steady state of its first input, and that input.

    "At rest" here is the fit's ``steady``: the state the first input would hold. A
    TCLab's PRBS starts at the room's temperature with heater 1 off, but its first
    row is already 70 %, so T1 climbs from the first sample: not that steady state.
    """
    from ..identify.records import starts_at_rest, units_of

    d = next(d for d in records if not starts_at_rest(d.temperature_c))
    name = d.path.name if d.path else str(d.meta.get("name", "the record"))
    u0 = float(d.voltage_v[0])
    return f"{name} does not start in the steady state of its first input, {u0:g} {units_of(d)['input']}"


def _job_from_args(args: argparse.Namespace) -> Job:
    from ..identify.fit import FitOptions
    from ..identify.job import Job, Selection

    if not args.data:
        raise ConfigError("give a job YAML file or --data CSV [CSV ...] (see thermo-casadi identify --help)")
    specs = tuple(parse_structure(s, i) for i, s in enumerate(args.structure))
    _check_unique(specs)
    estimation, validation = _prepared(args)
    mode = _initial_state(args, estimation)
    if mode == "estimate" and not args.initial_state:
        print(f"initial state: auto -> estimate ({_not_steady(estimation)})")
    return Job(
        name=args.data[0].stem,
        estimation=tuple(estimation),
        validation=tuple(validation),
        models=specs,
        options=FitOptions(initial_state=mode),
        selection=Selection(),
        plots=not args.no_plots,
    )


def _check_unique(specs) -> None:
    names = [s.name for s in specs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"--structure: name {twice[0]!r} given twice; add name=... to tell them apart")


def _options(args: argparse.Namespace, base):
    from ..identify.job import parse_ambient

    changes = {}
    if args.solver:
        changes["solver"] = args.solver
    if args.jit:
        changes["jit"] = True
    if args.ambient is not None:
        value = args.ambient if args.ambient == "estimate" else _float(args.ambient)
        changes["ambient_c"] = parse_ambient(value, "--ambient")
    return base.replace(**changes) if changes else base


def _search(args: argparse.Namespace) -> tuple[int, dict]:
    from ..identify.fit import FitOptions
    from ..identify.search import SearchSpace
    from ..identify.search_run import run_search

    if args.split is not None and args.validation:
        raise ConfigError("give --validation or --split, not both")
    if args.max_delay is not None and args.max_delay < 0:
        raise ConfigError(f"--max-delay {args.max_delay}: expected a number of samples >= 0")
    estimation, validation = _prepared(args)
    name = args.data[0].stem
    out = args.out if args.out is not None else Path("out") / "identify" / name
    space = SearchSpace(max_delay=args.max_delay)
    progress = _search_progress(space)
    extra = {
        "datasets": {
            "estimation": [str(p) for p in args.data],
            "validation": [str(p) for p in args.validation],
        }
    }
    result, written = run_search(
        estimation,
        validation,
        args.split,
        space,
        _options(args, FitOptions()),
        args.initial_state or "auto",
        out,
        plots=not args.no_plots,
        extra=extra,
        verbose=args.verbose,
        progress=progress,
    )
    progress.close()
    held = (
        "the given validation record(s)"
        if validation
        else f"the last {1 - (args.split or 0.5):.0%} of the record"
    )
    return _print_search(name, result, written, held, args.top)


def _search_job(job: Job, args: argparse.Namespace) -> tuple[int, dict]:
    from ..identify.search_run import run_search

    out = args.out if args.out is not None else Path("out") / "identify" / job.name
    progress = _search_progress(job.search)
    result, written = run_search(
        job.estimation,
        job.validation,
        job.split,
        job.search,
        _options(args, job.options),
        args.initial_state or job.initial_state or job.options.initial_state,
        out,
        plots=job.plots and not args.no_plots,
        extra={"job": {"name": job.name, "file": job.source}},
        verbose=args.verbose,
        progress=progress,
    )
    progress.close()
    held = "the job's validation datasets" if job.validation else "the held-out part of each record"
    return _print_search(job.name, result, written, held, args.top)


def _search_progress(space):
    """A :class:`~thermo_casadi.identify.progress.Progress` expecting the space's structures and a few
    neighbouring delays (the walk may fit more; the count then goes on)."""
    from ..identify.progress import Progress
    from ..identify.search import TOP_STRUCTURES

    return Progress("search", len(space.structures(0)) + 2 * TOP_STRUCTURES * space.neighbours)


def _print_search(name: str, result, written, held: str, top: int) -> tuple[int, dict]:
    print(
        f"identify: {name}: structure search, delays {result.min_delay}..{result.max_delay} samples "
        f"({result.delay_source}), "
        f"initial state {result.initial_state}, validated on {held}"
    )
    from ..identify.report import search_footer
    from ..identify.summary import units_line, units_of_result

    print(result.table(top))
    shown = min(top, len(result.rows)) if top else len(result.rows)
    if shown < len(result.rows):
        print(f"... {len(result.rows) - shown} more rows in {written['table']}")
    for line in search_footer(result):
        print(line)
    if result.rows:
        print(units_line(units_of_result(result.rows[0].result)))
    refused = f", {len(result.refused)} refused (listed above)" if result.refused else ""
    print(
        f"search time: {result.wall_s:.1f} s wall, {result.cpu_s:.1f} s CPU for {result.fits} fits{refused} "
        f"(one process; the CPU time is what one free core needs)"
    )
    from ..identify.summary import search_summary

    code = _report_selected(result, written)
    return code, search_summary(result, written, name, code)


def _report_selected(result, written) -> int:
    from ..identify.delay import describe_delay
    from ..identify.report import unique
    from ..identify.search import PARSIMONY, look_alikes, row_label

    chosen = result.selected
    if chosen is None:
        why = (
            "every structure was refused (the reasons are listed above)"
            if result.refused and not result.rows
            else "every structure was flagged or refused (see the legend above)"
        )
        print(f"selected: none -- {why}")
        for w in result.warnings:
            print(f"warning: {w}")
        print(f"wrote {written['result']}")
        return 1
    r = chosen.result
    print(
        f"selected: {chosen.name} ({row_label(chosen)}): validation fit {chosen.validation_fit:.2f} %, "
        f"dead time {describe_delay(chosen.delay, r.model.dt_s)} (rule: fewest "
        f"parameters among the models within {100 * (PARSIMONY - 1):g} % of the best validation error)"
    )
    bad = set(r.std_not_meaningful)
    for k, v in r.params.items():
        mark = "  (std not meaningful)" if k in bad else ""
        print(f"  {k:10s} {v:12.6g} +- {r.std.get(k, float('nan')):.3g}{mark}")
    print(
        f"  ambient    {r.model.ambient_c:12.6g} {r.units['output']}   dt {r.model.dt_s:g} s   "
        f"RMSE {r.metrics['rmse_c']:.3g} {r.units['output']} (input in {r.units['input']})"
    )
    for w in unique(r.warnings):
        print(f"warning: {chosen.name}: {w}")
    for w in result.warnings:  # the search's own: worse than ARX / the mean, complex poles, baseline
        print(f"warning: {w}")
    for note in (*result.notes, *look_alikes(result)):
        print(f"note: {note}")
    plots = f", {len(written['plots'])} plot(s)" if written["plots"] else ""
    print(f"wrote {written['result']}, {written['model']}{plots}")
    return 0


def _run(args: argparse.Namespace) -> int:
    if not args.json:
        return _identify(args)[0]
    import contextlib
    import json
    import sys

    from ..errors import ThermoCasadiError

    out = sys.stdout
    try:
        with contextlib.redirect_stdout(sys.stderr):  # stdout carries the JSON document alone
            code, summary = _identify(args)
    except ThermoCasadiError as exc:  # a script reads why from the document; the line still goes to stderr
        out.write(json.dumps({"command": "identify", "exit_code": 2, "error": str(exc)}) + "\n")
        raise
    out.write(json.dumps(summary, indent=2) + "\n")
    return code


def _identify(args: argparse.Namespace) -> tuple[int, dict]:
    """Run the command; its exit status and the ``--json`` summary."""
    from ..dataset import read_dataset
    from ..identify.job import load_job, run_job

    if args.job is not None:
        if args.data or args.structure:
            raise ConfigError("give either a job file or --data/--structure, not both")
        job = load_job(args.job)
        if args.validation:
            from ..identify.data import check_records

            validation = tuple(read_dataset(p) for p in args.validation)
            check_records(validation)
            job = _replace(job, validation=validation)
        if args.no_plots:
            job = _replace(job, plots=False)
        if job.search is not None:
            return _search_job(job, args)
        if args.initial_state:
            job = _replace(
                job,
                options=job.options.replace(initial_state=_initial_state(args, job.estimation)),
            )
    elif not args.structure:
        if not args.data:
            raise ConfigError(
                "give a job YAML file or --data CSV [CSV ...] (see thermo-casadi identify --help)"
            )
        return _search(args)
    else:
        job = _job_from_args(args)
    job = _replace(job, options=_options(args, job.options))
    _check_network_solver(job)
    from ..identify.progress import Progress

    progress = Progress("identify", len(job.models))
    result = run_job(job, args.out, verbose=args.verbose, progress=progress)
    progress.close()
    print(
        f"identify: {job.name}: {len(result.results)} model(s), "
        f"{sum(len(d) for d in job.estimation)} estimation samples, solver {job.options.solver}"
    )
    from ..identify.report import comparison_legend, unique
    from ..identify.summary import units_line, units_of_result

    print(result.table)
    print(comparison_legend(result.results, result.selected))
    print(units_line(units_of_result(result.results[0])))
    said: dict[str, list[str]] = {}  # one warning shared by five models is said once, naming all five
    for r in result.results:
        for w in unique(r.warnings):
            said.setdefault(w, []).append(r.name)
    for w, names in said.items():
        print(f"warning: {', '.join(names)}: {w}")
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
    from ..identify.summary import job_summary

    return 0, job_summary(result.results, result.selected, result.written, job.name)


def _check_network_solver(job: Job) -> None:
    from ..identify.network_job import NetworkModelSpec

    if job.options.solver != "lm" and any(isinstance(m, NetworkModelSpec) for m in job.models):
        raise ConfigError(
            f"--solver {job.options.solver}: expected lm with a network structure "
            "(the network is fitted by Levenberg-Marquardt only)"
        )


def _float(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def _replace(job: Job, **changes) -> Job:
    from dataclasses import replace

    return replace(job, **changes)

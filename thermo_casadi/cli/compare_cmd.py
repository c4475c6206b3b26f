"""``thermo-casadi compare RUN_DIR ...``: several runs side by side."""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from . import values
from .options import print_json

#: (metrics.json run key, column title, format)
COLUMNS = (
    ("mean_heating_c_per_s", "heat C/s", "{:+.1f}"),
    ("mean_cooling_c_per_s", "cool C/s", "{:+.1f}"),
    ("worst_overshoot_c", "overshoot C", "{:.2f}"),
    ("worst_error_after_s_c", "err>3s C", "{:.3f}"),
    ("worst_hold_error_c", "hold err C", "{:.3f}"),
    ("unsettled_transitions", "unsettled", "{:d}"),
    ("total_time_s", "time s", "{:.1f}"),
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command."""
    p = sub.add_parser(
        "compare",
        help="put several runs side by side: table + one plot",
        description="Compare run folders (from 'thermo-casadi run'): a metrics table, "
        "compare.json and compare.png (e.g. the paper's Figs. 10-12 as one figure).",
    )
    p.add_argument("runs", nargs="+", type=Path, help="run folders with log.csv and metrics.json")
    p.add_argument("--names", nargs="+", help="labels for the runs (default: folder names)")
    p.add_argument(
        "--out", type=values.folder, default=Path("out/compare"), help="output folder (out/compare)"
    )
    p.add_argument("--title", default="runs compared", help="figure title")
    p.add_argument(
        "--json",
        action="store_true",
        help="print compare.json's content on stdout (the table goes to stderr)",
    )
    p.set_defaults(func=_compare)


def load_run(folder: Path) -> tuple[dict[str, Any], dict]:
    """``(metrics, log columns)`` of a run folder."""
    from ..pcr.runlog import read_run_log

    metrics_path = folder / "metrics.json"
    if not metrics_path.exists():
        raise ConfigError(f"{folder}: not a run folder (no metrics.json)")
    try:
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:  # a run killed mid-write, or not ours
        raise ConfigError(f"{metrics_path}: not a readable metrics.json ({exc})") from None
    if not isinstance(metrics, dict) or not isinstance(metrics.get("run"), dict):
        raise ConfigError(
            f"{metrics_path}: no 'run' figures; expected the metrics.json a finished run writes"
        )
    return metrics, read_run_log(folder / "log.csv")


def _same_input(loaded: list[tuple[str, dict[str, Any], dict]], folders: list[Path]) -> None:
    """One input panel holds one unit: runs on boards with different inputs (V, %) are refused."""
    from ..pcr.runlog import input_column

    columns = {input_column(log) for _, _, log in loaded}
    if len(columns) > 1:
        pairs = zip(folders, loaded, strict=True)
        seen = ", ".join(f"{f} has {input_column(log)}" for f, (_, _, log) in pairs)
        raise ConfigError(f"compare: the runs have different inputs ({seen}); compare runs of one board kind")


def format_table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    """Plain-text table of the runs' metrics."""
    width = max(8, *(len(name) for name, _ in rows))
    # "err>3s" on the chip: the delay the runs' metrics took the error after a step at
    after = {run.get("error_after_s", 3.0) for _, run in rows}
    titles = [f"err>{after.pop():g}s C" if k == "worst_error_after_s_c" and len(after) == 1 else t
              for k, t, _ in COLUMNS]  # fmt: skip
    lines = ["run".ljust(width) + "".join(f"{title:>13}" for title in titles)]
    for name, run in rows:
        cells = []
        for key, _, fmt in COLUMNS:
            value = run.get(key)
            cells.append(f"{'-' if value is None else fmt.format(value):>13}")
        lines.append(name.ljust(width) + "".join(cells))
    return "\n".join(lines)


#: ``plot_comparison`` argument of each program ``spec`` key drawn in the error panel.
SPEC_LINES = (("overshoot_c", "max_overshoot_c"), ("hold_c", "max_hold_error_c"))


def program_spec(folder: Path) -> dict[str, float]:
    """The ``spec`` of the program a run folder ran (its ``run.yaml``), ``{}`` if it has none."""
    from ..config import load_yaml

    try:
        program = load_yaml(folder / "run.yaml").get("program") or {}
    except (ConfigError, OSError, AttributeError):  # an older or partial folder: the chip's defaults
        return {}
    spec = program.get("spec") if isinstance(program, dict) else None
    return {k: float(v) for k, v in spec.items()} if isinstance(spec, dict) else {}


def _compare(args: argparse.Namespace) -> int:
    from ..pcr.report import plot_comparison
    from ..serialize import write_json

    names = args.names or [p.name for p in args.runs]
    if len(names) != len(args.runs):
        raise ConfigError(f"--names: got {len(names)} names for {len(args.runs)} runs")
    loaded = [(name, *load_run(folder)) for name, folder in zip(names, args.runs, strict=True)]
    _same_input(loaded, args.runs)
    rows = [(name, metrics["run"]) for name, metrics, _ in loaded]
    say = partial(print, file=sys.stderr) if args.json else print
    say(format_table(rows))
    out: Path = args.out
    summary = {
        "runs": [{"name": n, "folder": str(f), "run": r} for (n, r), f in zip(rows, args.runs, strict=True)]
    }
    write_json(out / "compare.json", summary)
    spec = program_spec(args.runs[0])  # the error panel's lines: the program's spec, if it states one
    lines = {arg: spec[key] for arg, key in SPEC_LINES if key in spec}
    plot_comparison([(name, log) for name, _, log in loaded], out / "compare.png", args.title, **lines)
    say(f"wrote {out / 'compare.json'}, {out / 'compare.png'}")
    if args.json:
        print_json(summary)
    return 0

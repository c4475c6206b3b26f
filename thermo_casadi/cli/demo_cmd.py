"""``thermo-casadi demo``: experiment -> identify -> tune -> codegen -> PCR runs -> report."""

from __future__ import annotations

import argparse
from pathlib import Path

from . import values


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    p = sub.add_parser(
        "demo",
        help="the whole workflow on the simulated board, with a summary",
        description="On the simulated board: identification experiments, prediction-error fits, ITSE "
        "tuning, C code generation, the paper's Fig. 10 set points and a short PCR program with the "
        "compiled controller, and the paper's controllers for comparison. Each step's artefacts go into "
        "--out; a summary is printed at the end. The pipeline learns the plant from its own experiments.",
    )
    p.add_argument(
        "--board",
        choices=("chip", "tclab"),
        default="chip",
        help="chip: the simulated micro-PCR chip (default); tclab: the TCLab emulator, lock-step "
        "(experiment, identify, tune, codegen, run of tclab_30_50_40, compare with the shipped default)",
    )
    p.add_argument(
        "--plant",
        type=Path,
        help="plant YAML of the simulated board (default: paper model 4; for --board tclab a kind: tclab "
        "plant, default the emulator's)",
    )
    p.add_argument(
        "--out",
        type=values.folder,
        default=None,
        help="output folder (default out/demo, out/demo_tclab for --board tclab)",
    )
    p.add_argument("--no-compare", action="store_true", help="skip the paper-controller comparison")
    p.add_argument("--no-plots", action="store_true", help="write no PNGs (every other artefact as always)")
    p.set_defaults(func=run)


def artefacts(out: Path) -> list[str]:
    """What the demo wrote into ``out``: its summary files, then the step folders that exist."""
    files = [p.name for p in sorted(out.glob("summary.*")) if p.is_file()]
    steps = sorted(p.name for p in out.iterdir() if p.is_dir() and p.name[:2].isdigit())
    return files + steps


def run(args: argparse.Namespace) -> int:
    """Run the demo; 0 when every run completed."""
    if args.board == "tclab":
        return _tclab(args)
    from ..demo import run_demo

    out = args.out or Path("out/demo")
    result = run_demo(out, args.plant, compare=not args.no_compare, plots=not args.no_plots)
    print(f"\nartefacts in {result.out_dir}/ ({', '.join(artefacts(Path(result.out_dir)))})")
    ok = all(r["status"] == "completed" for r in result.summary["runs"].values())
    return 0 if ok else 3


def _tclab(args: argparse.Namespace) -> int:
    """``demo --board tclab``; 0 when both runs completed."""
    from ..demo_tclab import run_tclab_demo

    result = run_tclab_demo(args.out or Path("out/demo_tclab"), args.plant, plots=not args.no_plots)
    print(f"\nartefacts in {result.out_dir}/ ({', '.join(artefacts(Path(result.out_dir)))})")
    return 0 if all(r["status"] == "completed" for r in result.summary["runs"].values()) else 3

"""``thermo-casadi robustness``: one controller over a batch of chips (Monte Carlo), in process or on Dask."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from . import values
from .choices import SCHEDULER_ENV
from .options import print_json

#: The program when none is given (a shipped config, found by name).
DEFAULT_PROGRAM = "paper_fig10"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``robustness`` command."""
    p = sub.add_parser(
        "robustness",
        help="run one controller on a batch of chips (Monte Carlo over a spread or a fit's covariance)",
        description="Draw a batch of chips from a spread YAML and / or an identification's covariance, "
        "run the program on every chip with the same controller (in-process batch simulation of the "
        "lock-step board, on Dask when installed), and write robustness.json, summary.txt, "
        "robustness.png and worst_plant.yaml (replay it with: run --plant worst_plant.yaml).",
    )
    p.add_argument(
        "--program", type=Path, default=None, help="PCR program YAML or shipped name (default paper_fig10)"
    )
    p.add_argument(
        "--controller",
        default=None,
        help="preset name (default, paper, paper_no_antiwindup, linear_pi), gains.json, NAME:gains.json, "
        "or a codegen folder (default: 'default', ITSE-tuned on the model)",
    )
    p.add_argument(
        "--model", type=Path, help="model YAML for the controller (default: gains.json's, else model 4)"
    )
    p.add_argument(
        "--spread", type=Path, help="spread YAML (relative / absolute spreads per plant parameter)"
    )
    p.add_argument(
        "--from-identification",
        type=Path,
        metavar="RESULT_JSON",
        help="sample the model parameters from this identification's covariance",
    )
    p.add_argument("--fit", help="with --from-identification: which model (default: the selected one)")
    p.add_argument(
        "--plant", type=Path, help="base chip (plant YAML; default: the spread's plant, else model 4)"
    )
    p.add_argument("--samples", type=values.integer(1), default=1000, help="chips to draw (default 1000)")
    p.add_argument(
        "--seed",
        type=values.integer(0),
        default=0,
        help="seed of the draws and of every chip's noise (default 0)",
    )
    p.add_argument(
        "--spec",
        default="",
        help="overshoot=C,hold=C,after=S, over the program's 'spec:' (default: the paper's "
        "overshoot=0.8,hold=0.1,after=3)",
    )
    p.add_argument(
        "--scheduler",
        help=f"Dask scheduler address, e.g. tcp://HOST:8786 (default ${SCHEDULER_ENV}, else a LocalCluster)",
    )
    p.add_argument(
        "--workers",
        type=values.integer(1),
        help="LocalCluster worker processes (default: one per core; 1 = no Dask)",
    )
    p.add_argument(
        "--chunk-size", type=values.integer(1), help="chips per chunk (default: 2 chunks per worker, <= 500)"
    )
    p.add_argument(
        "--final-hold", type=values.seconds, default=10.0, help="seconds of a final 'hold_s: 0' step (10)"
    )
    p.add_argument(
        "--tune",
        action="store_true",
        help="first find the PI gains that keep the most chips of a training batch (drawn with seed+1, "
        "--tune-samples chips) in spec, write them as tuned_gains.json, then run the study with them",
    )
    p.add_argument(
        "--tune-samples", type=values.integer(1), default=200, help="training chips for --tune (200)"
    )
    p.add_argument("--no-plots", action="store_true", help="skip robustness.png")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the summary (fraction in spec, worst chip, where it ran, the files) as JSON on stdout; "
        "the report goes to stderr",
    )
    p.add_argument(
        "--out", type=values.folder, default=Path("out/robustness"), help="output folder (out/robustness)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Draw the batch, run it, write the folder; exit 0 (the fraction in spec is reported, not judged)."""
    from ..board.simconfig import load_sim_config
    from ..model import load_model
    from ..pcr.program import load_program
    from ..robustness.controller import resolve_controller
    from ..robustness.evaluate import Spec, parse_spec
    from ..robustness.execute import plan_execution
    from ..robustness.spread import (
        batch_from_identification,
        batch_from_spread,
        load_fitted_model,
        load_spread,
    )
    from ..robustness.study import StudySettings, run_study
    from ..robustness.tclab_spread import is_tclab_spread, run_tclab_study

    if args.spread is not None and is_tclab_spread(args.spread):  # units of a TCLab: their own loop
        return run_tclab_study(args)
    if args.spread is None and args.from_identification is None:
        raise ConfigError("robustness: give --spread FILE and / or --from-identification result.json")
    if args.fit and not args.from_identification:
        raise ConfigError(f"--fit {args.fit}: applies to --from-identification only (a spread has no fits)")
    execution = plan_execution(args.scheduler, args.workers)  # a bad scheduler is refused first
    program = load_program(args.program or DEFAULT_PROGRAM)
    spec = parse_spec(args.spec, Spec(**dict(program.spec)))  # the program's spec, then --spec
    base = load_sim_config(args.plant) if args.plant else None
    spread = load_spread(args.spread, base) if args.spread else None
    if args.from_identification:
        fitted = load_fitted_model(args.from_identification, args.fit)
        batch = batch_from_identification(fitted, args.samples, args.seed, base=base, spec=spread)
        nominal_model = fitted.model
        board = (spread.base if spread else base) or load_sim_config(None)
        nominal = board.replace(kind="hammerstein", model=fitted.model.replace(dt_s=board.dt_s), network=None)
    else:
        assert spread is not None
        batch = batch_from_spread(spread, args.samples, args.seed)
        nominal = spread.base
        nominal_model = nominal.model
    model = load_model(args.model) if args.model else nominal_model
    recipe = resolve_controller(
        args.controller, model=model, v_max_v=nominal.sensor.v_max_v, dt_s=nominal.dt_s
    )
    if args.tune:
        recipe = _tune(args, recipe, program, spec, spread, base)
    settings = StudySettings(
        spec=spec,
        final_hold_s=args.final_hold,
        scheduler=args.scheduler,
        workers=args.workers,
        chunk_size=args.chunk_size,
        plots=not args.no_plots,
    )
    payload = run_study(
        recipe,
        program,
        batch,
        args.out,
        settings,
        requested=args.samples,
        seed=args.seed,
        nominal=nominal,
        log=_say(args),
        execution=execution,
    )
    files = [
        "robustness.json",
        "summary.txt",
        *([] if args.no_plots else ["robustness.png"]),
        "worst_plant.yaml",
    ]
    _say(args)(f"wrote {args.out}/ ({', '.join(files)})")
    if args.json:
        print_json(json_summary(payload, args.out, files))
    return 0


def json_summary(payload: dict[str, Any], out: Path, files: list[str]) -> dict[str, Any]:
    """What ``--json`` prints: ``robustness.json`` without the per-chip records, and the files written.

    Parameters
    ----------
    payload
        The ``robustness.json`` content.
    out
        The output folder.
    files
        The files written into it.

    Returns
    -------
    dict
    """
    keys = ("complete", "seed", "samples_requested", "samples_run", "in_spec", "fraction_in_spec", "spec")
    return {
        "controller": payload["controller"].get("label"),
        "program": payload["program"].get("name"),
        **{k: payload[k] for k in keys},
        "rejected": len(payload["rejected"]),
        "worst": payload.get("worst"),
        "execution": payload["execution"],
        "folder": str(out),
        "files": [str(out / f) for f in files],
    }


def _say(args: argparse.Namespace) -> Callable[..., None]:
    """Where the human report goes: stdout, or stderr when stdout carries ``--json``."""
    return partial(print, file=sys.stderr) if args.json else print


def _tune(args: argparse.Namespace, recipe, program, spec, spread, base):
    """Robust gains on a training batch independent of the study's (seed + 1); writes tuned_gains.json."""
    from ..robustness.spread import batch_from_identification, batch_from_spread, load_fitted_model
    from ..robustness.tuning import robust_gains, write_gains_file

    seed = args.seed + 1
    if args.from_identification:
        fitted = load_fitted_model(args.from_identification, args.fit)
        training = batch_from_identification(fitted, args.tune_samples, seed, base=base, spec=spread)
    else:
        training = batch_from_spread(spread, args.tune_samples, seed)
    _say(args)(
        f"robustness --tune: {len(training.chips)} training chips (seed {seed}), grid around kc "
        f"{recipe.gains['kc']:.4f}, ti {recipe.gains['ti_s']:.4f} s"
    )
    tuned, points = robust_gains(
        recipe, training.chips, program, spec, final_hold_s=args.final_hold, log=_say(args)
    )
    args.out.mkdir(parents=True, exist_ok=True)
    path = write_gains_file(
        args.out / "tuned_gains.json",
        tuned,
        points,
        {"samples": len(training.chips), "seed": seed, "source": training.source},
    )
    best = max(points, key=lambda p: (p.fraction_in_spec, -p.mean_worst_ratio))
    _say(args)(
        f"robust gains: kc {best.kc:.4f}, ti {best.ti_s:.4f} s ({100 * best.fraction_in_spec:.1f} % of the "
        f"training chips in spec) -> {path}"
    )
    return tuned

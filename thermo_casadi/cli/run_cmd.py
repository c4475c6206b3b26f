"""``thermo-casadi run PROGRAM``: run a PCR program on a board with the compiled controller."""

from __future__ import annotations

import argparse
import functools
import json
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from . import values
from .board_cmd import add_device_options, add_tclab_options, baudrate_kwargs, tclab_kwargs
from .choices import CONTROLLERS, DEFAULT_HOST_LIMIT_C, FAN_POLICIES, MAX_HOST_LIMIT_C
from .options import DeprecatedFlag

EXIT_SIGINT = 130  # as runtime.signals.EXIT_SIGINT (not imported at start-up: the CLI loads fast)

if TYPE_CHECKING:  # annotations only: the modules load when the command runs
    from ..pcr.runner import RunResult
    from ..pcr.sequencer import ProgramSequencer

#: Block cycler used for the comparison the run prints.
COMMERCIAL_RATE_C_PER_S = 3.0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``run`` command."""
    p = sub.add_parser(
        "run",
        help="run a PCR program on the simulated or a real board",
        description="Run a PCR program in the real-time loop with the compiled controller. "
        "On a simulated board (--device sim) the loop runs lock-step (as fast as possible) unless "
        "--clock realtime; hardware always runs in real time. "
        "Writes log.csv, events.jsonl, run.yaml, metrics.json and report.png into --out "
        "(default: a new folder out/runs/<UTC time>_<program>); a folder another run is writing "
        "into, or one that holds a run, is refused (--force moves the old run aside). "
        "SIGINT (Ctrl-C), SIGTERM, SIGHUP and SIGQUIT stop the run: heater off, a heater_off row, "
        "the folder written. Exit status: 0 completed, 3 tripped (a safety interlock, a lost board, "
        "a full disk), 2 refused (bad input), 130 interrupted by SIGINT, 143 by SIGTERM, SIGHUP or SIGQUIT.",
    )
    p.add_argument("program", type=Path, help="PCR program YAML (configs/pcr/)")
    add_device_options(p)
    add_tclab_options(p)
    p.add_argument(
        "--controller",
        default="default",
        metavar="NAME|gains.json|NAME:gains.json|DIR",
        help=f"a controller name ({', '.join(CONTROLLERS)}; a PI is ITSE-tuned on the model now), a "
        "gains.json from tune, NAME:gains.json, or a codegen folder (default: default)",
    )
    p.add_argument("--law", action=DeprecatedFlag, new="--controller NAME", help=argparse.SUPPRESS)
    p.add_argument(
        "--model", type=Path, help="model YAML for the controller (default: gains.json's, else model 4)"
    )
    p.add_argument(
        "--final-hold",
        type=values.seconds,
        default=None,
        help="seconds to keep a final 'hold_s: 0' step (default: 10 s fast, until Ctrl-C real time)",
    )
    p.add_argument("--fan", choices=FAN_POLICIES, default="always_on", help="fan policy (always_on)")
    p.add_argument(
        "--max-c",
        type=values.number(0.0, MAX_HOST_LIMIT_C, exclusive_minimum=True, unit="C"),
        help="host over-temperature trip in C (default: the program's limits.max_temperature_c, else "
        f"{DEFAULT_HOST_LIMIT_C:g})",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="run gains whose simulated closed loop overshoots > 50 %% or does not settle, and move a "
        "run already in --out aside into <out>.old-N (never deleted)",
    )
    p.add_argument(
        "--out",
        type=values.folder,
        help="run folder (default: a new out/runs/<UTC time>_<program>)",
    )
    p.add_argument(
        "--no-plots", action="store_true", help="write no report.png (the log and metrics as always)"
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the summary as one JSON object on stdout (the other lines go to stderr)",
    )
    p.set_defaults(func=run, law=None)


def run(args: argparse.Namespace) -> int:
    """Run the program; exit status as the command's help says (0, 2, 3, 130, 143)."""
    from ..board.devices import device_channels
    from ..control.checks import check_model_for_control
    from ..model import load_model
    from ..pcr.program import load_program
    from ..pcr.progress import ProgressLine
    from ..pcr.runfolder import RunFolderLock, new_run_folder
    from ..pcr.sequencer import ProgramSequencer
    from ..runtime.signals import StopOnSignals
    from ..session import Session

    say = functools.partial(print, file=sys.stderr if args.json else sys.stdout)
    tclab = tclab_kwargs(args)  # a TCLab's options for another board: one line, before anything
    program = load_program(args.program)
    # --max-c overrides the program's limits.max_temperature_c; checked before the board is opened
    safety = None if args.max_c is None else program.safety.replace(max_temperature_c=args.max_c)
    program.check_against(safety or program.safety, "--max-c" if args.max_c is not None else None)
    model = load_model(args.model) if args.model else None
    if model is not None:
        check_model_for_control(model, str(args.model))
    out: Path = args.out or new_run_folder(args.program.stem)
    spec = args.controller if args.law is None else _with_law(args.controller, args.law)
    board = device_channels(args.device, args.dt)  # its name and pace, before it is opened
    chip = program.estimate_duration_s(*board.rates_c_per_s, start_c=25.0)
    block = program.estimate_duration_s(COMMERCIAL_RATE_C_PER_S, COMMERCIAL_RATE_C_PER_S, start_c=25.0)
    say(
        f"{program.name}: {len(program.flatten())} steps, "
        f"about {chip / 60:.1f} min on the {board.board_name} "
        f"({block / 60:.1f} min on a {COMMERCIAL_RATE_C_PER_S:g} C/s block cycler)"
    )
    sessions: list[Session] = []  # the signal handler's way to the session once it is open
    signals = StopOnSignals(lambda by: bool(sessions) and sessions[0].stop(by, interrupted=True))
    try:
        with (
            signals,
            RunFolderLock(out, move_aside=args.force) as lock,
            Session.open(
                args.device,
                plant=args.plant,
                faults=args.faults,
                realtime=args.clock == "realtime",
                calibration=args.calibration,
                **baudrate_kwargs(args),
                **tclab,
            ) as session,
        ):
            sessions.append(session)
            if lock.moved_to is not None:
                say(f"--force: the run that was in {out} is now in {lock.moved_to}")
            final_hold = (
                args.final_hold if args.final_hold is not None else (None if session.realtime else 10.0)
            )
            interactive = sys.stdin is not None and sys.stdin.isatty()
            sequencer = ProgramSequencer(program, final_hold_s=final_hold, auto_resume=not interactive)
            prepared = session.prepare(spec, model=model, workdir=out / "codegen", force=args.force)
            say(f"controller: {_describe(prepared.description)}")
            progress = ProgressLine(program, sequencer, input_unit=session.channels.input.unit)
            if interactive and any(s.pause is not None for s in program.flatten()):
                threading.Thread(target=_resume_on_enter, args=(sequencer,), daemon=True).start()
                say("pause steps: press Enter to resume")
            try:
                result = session.run(
                    program,
                    prepared,
                    out_dir=out,
                    final_hold_s=final_hold,
                    fan_policy=args.fan,
                    safety=safety,
                    safety_from="--max-c" if args.max_c is not None else None,
                    on_sample=progress,
                    sequencer=sequencer,
                    plots=not args.no_plots,
                )
            finally:
                progress.close()
    except KeyboardInterrupt:  # before the loop ran: nothing was switched on
        code = signals.exit_code or EXIT_SIGINT
        print(f"interrupted before the run started (exit {code}); the heater was never on", file=sys.stderr)
        return code
    code = exit_status(result.status, signals.exit_code)
    _report(result, say)
    if args.json:
        _print_json(result, code, lock.moved_to)
    return code


def _describe(description: dict) -> str:
    """``NAME (kind, anti-windup X, loop delay N sample(s)), backend``: what codegen prints too."""
    parts = [description["kind"]]
    if "anti_windup" in description:
        parts.append(f"anti-windup {description['anti_windup']}")
    if "delay_samples" in description:
        parts.append(f"loop delay {description['delay_samples']} sample(s)")
    return f"{description['name']} ({', '.join(parts)}), {description['backend']}"


def exit_status(status: str, signal_code: int | None = None) -> int:
    """The exit status of a run that ended with ``status``.

    ``0`` completed (or stopped on request), ``3`` tripped, ``130`` interrupted by
    Ctrl-C, ``143`` by SIGTERM / SIGHUP / SIGQUIT (``signal_code`` says which).
    """
    if status == "interrupted":
        return signal_code or EXIT_SIGINT
    return {"completed": 0, "stopped": 0, "tripped": 3}.get(status, 1)


def _print_json(result: RunResult, code: int, moved_to: Path | None) -> None:
    from ..serialize import to_plain

    m = result.metrics
    summary = {
        "status": result.status,
        "exit_status": code,
        "out_dir": str(result.out_dir),
        "moved_aside_to": None if moved_to is None else str(moved_to),
        "trip": m.get("trip"),
        "run": m.get("run"),
        "controller": m.get("controller"),
        "not_written": m.get("not_written"),
    }
    print(json.dumps(to_plain(summary)))


def _with_law(controller: str, law: str) -> str:
    """The old ``--controller gains.json --law NAME`` as one spec (``NAME:gains.json``)."""
    return law if controller == "default" else f"{law}:{controller}"


def _resume_on_enter(sequencer: ProgramSequencer) -> None:
    """Each line typed on the terminal resumes the pause step in force."""
    for _ in sys.stdin:
        sequencer.resume()


def _report(result: RunResult, say: Callable[..., None] = print) -> None:
    from ..pcr.metrics import after_text

    m = result.metrics["run"]
    fmt = lambda v, f: "-" if v is None else f.format(v)  # noqa: E731
    say(
        f"{result.status}: {m['samples']} samples, {m['total_time_s']:.1f} s; heating "
        f"{fmt(m['mean_heating_c_per_s'], '{:+.1f}')} C/s, cooling "
        f"{fmt(m['mean_cooling_c_per_s'], '{:+.1f}')} C/s, worst overshoot "
        f"{fmt(m['worst_overshoot_c'], '{:.2f}')} C, worst error {after_text(m)} after a step "
        f"{fmt(m['worst_error_after_s_c'], '{:.3f}')} C"
    )
    if m.get("worst_time_ratio") is not None:
        say(
            f"settling within +-{m['band_c']:g} C vs the minimum time the model allows: "
            f"mean {m['mean_time_ratio']:.2f}x, worst {m['worst_time_ratio']:.2f}x"
        )
    stats = result.metrics.get("controller")
    if stats:
        say(
            f"MPC solve time ({stats['backend']}): median {stats['median_ms']:.2f} ms, "
            f"p99 {stats['p99_ms']:.2f} ms, max {stats['max_ms']:.2f} ms, failures {stats['failures']}"
        )
    lost = result.metrics.get("not_written")
    if result.loop.trip_reason:  # one line, with what a full disk kept from being written
        print(
            f"SAFETY TRIP: {result.loop.trip_reason}: {result.loop.trip_detail} (heater off)"
            + (f"; not written: {lost}" if lost else ""),
            file=sys.stderr,
        )
    elif lost:
        print(f"not written: {lost}", file=sys.stderr)
    png = ", report.png" if (result.out_dir / "report.png").exists() else ""
    kept = "" if not lost else " as far as the disk took them"
    say(f"wrote {result.out_dir}/ (log.csv, events.jsonl, run.yaml, metrics.json{png}){kept}")

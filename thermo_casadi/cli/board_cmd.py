"""``thermo-casadi board-sim`` (a simulated board as its own process) and ``calibrate`` (two-point)."""

from __future__ import annotations

import argparse
import sys
import threading
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..errors import BoardError, ConfigError
from . import values
from .options import add_clock_option


def add_device_options(parser: argparse.ArgumentParser) -> None:
    """The options every command that talks to a board shares (``--clock`` default lockstep)."""
    parser.add_argument(
        "--device",
        default="sim",
        help="'sim' (simulated board, default), 'fw' (the board's C firmware compiled for the host), "
        "sim:// or fw://?plant=FILE&clock=..., or a serial port / pyserial URL",
    )
    parser.add_argument("--plant", type=Path, help="sim only: plant file (default: paper model 4)")
    parser.add_argument("--faults", type=Path, help="sim only: faults file (replaces the plant's faults:)")
    add_clock_option(parser, what="sim only: board clock")
    parser.add_argument(
        "--calibration", type=Path, help="calibration YAML (default: built-in / the sim's chip)"
    )
    parser.add_argument(
        "--baudrate",
        type=int,
        help="line speed of a real port (default: the board file's 57600, what the AT89C2051 board "
        "runs at 11.0592 MHz, docs/firmware.md)",
    )


def add_tclab_options(parser: argparse.ArgumentParser) -> None:
    """``--dt`` and ``--heater2``: what a TCLab device (``tclab://``, ``tclabsim://``) takes besides."""
    parser.add_argument(
        "--dt",
        type=values.number(0.5, unit="s"),
        default=None,
        help="TCLab only: sample time in s (default 1.0, at least 0.5; the DAQ board has its own)",
    )
    parser.add_argument(
        "--heater2",
        type=values.number(0.0, 100.0, unit="%"),
        default=0.0,
        metavar="PCT",
        help="TCLab only: heater 2, held over the run, in %% (default 0; T2 and heater 2 are logged)",
    )


def tclab_kwargs(args: argparse.Namespace) -> dict[str, float]:
    """``{"dt_s": ..., "heater2_pct": ...}`` from :func:`add_tclab_options`' options, those given.

    Raises
    ------
    ConfigError
        One of them given for a device that is not a TCLab (before anything is opened).
    """
    from ..board.tclab_ports import is_tclab_device

    out: dict[str, float] = {}
    if getattr(args, "dt", None) is not None:
        out["dt_s"] = float(args.dt)
    if getattr(args, "heater2", 0.0):
        out["heater2_pct"] = float(args.heater2)
    if out and not is_tclab_device(args.device):
        raise ConfigError(
            f"{args.device}: --dt and --heater2 apply to a TCLab (tclab://, tclabsim://); "
            "the DAQ board has its own sample time and one heater"
        )
    return out


def baudrate_kwargs(args: argparse.Namespace) -> dict[str, int]:
    """``{"baudrate": N}`` when ``--baudrate`` was given, else ``{}`` (the driver's default)."""
    return {"baudrate": args.baudrate} if getattr(args, "baudrate", None) else {}


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``board-sim`` and ``calibrate``."""
    sim = sub.add_parser(
        "board-sim",
        help="run a simulated DAQ board on a pseudo-terminal",
        description="Start a simulated board on a new pseudo-terminal and print its path; any serial "
        "client can connect (e.g. --device PATH). Runs until Ctrl-C (exit status 130) or SIGTERM, SIGHUP, "
        "SIGQUIT (143).",
    )
    sim.add_argument(
        "--board",
        choices=("daq", "tclab"),
        default="daq",
        help="daq: the paper's DAQ board (default); tclab: an emulated Temperature Control Lab "
        "(the TCLab sketch's text protocol, reset on open; plant file kind: tclab, docs/tclab.md)",
    )
    sim.add_argument(
        "--plant", type=Path, help="plant file (default: paper model 4; tclab: configs/plants/tclab.yaml)"
    )
    sim.add_argument("--faults", type=Path, help="faults file (replaces the plant's faults:)")
    add_clock_option(sim, what="board clock")
    sim.add_argument("--json", type=Path, help="write the board's counters here when it stops")
    sim.add_argument(
        "--firmware",
        action="store_true",
        help="serve the board's C firmware compiled for the host (pin-level AD7715/DAC8043 models) "
        "instead of the Python simulated board",
    )
    sim.set_defaults(func=_board_sim)

    cal = sub.add_parser(
        "calibrate",
        help="two-point calibration of the chip's Pt film (R0 and A)",
        description="Fit r0_ohm and a_per_c from ADC codes at two known temperatures. Give each point "
        "as 'T CODE', or as 'T' to measure the code now on --device (mean of --samples readings).",
    )
    cal.add_argument(
        "--point",
        nargs="+",
        action="append",
        required=True,
        metavar="T [CODE]",
        help="temperature (C) [ADC code]",
    )
    cal.add_argument("--base", type=Path, help="calibration whose electronics to keep (default: built-in)")
    cal.add_argument(
        "--samples", type=values.integer(1), default=50, help="readings averaged per measured point (50)"
    )
    cal.add_argument("--no-prompt", action="store_true", help="measure at once, do not wait for Enter")
    cal.add_argument("--out", type=Path, required=True, help="calibration YAML to write (JSON next to it)")
    add_device_options(cal)
    cal.set_defaults(func=_calibrate)


def _board_sim(args: argparse.Namespace) -> int:
    from ..board.faults import load_faults
    from ..board.simconfig import load_sim_config
    from ..board.simulated import SimulatedBoard
    from ..firmware.hostboard import FirmwareBoard

    if args.board == "tclab":
        return _tclab_sim(args)
    config = load_sim_config(args.plant)
    if args.faults is not None:
        config = config.replace(faults=load_faults(args.faults))
    board_class = FirmwareBoard if args.firmware else SimulatedBoard
    kind = "host-compiled firmware" if args.firmware else "Python board"
    return _serve(
        args, lambda: board_class(config, args.clock), f"{kind}, plant {config.name}", config.to_dict()
    )


def _tclab_sim(args: argparse.Namespace) -> int:
    """``board-sim --board tclab``: an emulated TCLab on a pseudo-terminal until a stop signal."""
    from ..board.tclab_plant import load_tclab_params
    from ..board.tclab_sim import TCLabSimBoard

    if args.faults is not None or args.firmware:
        raise ConfigError(
            "board-sim --board tclab: --faults and --firmware are for the DAQ board; "
            "give a TCLab's faults in its plant file (faults:, docs/tclab.md)"
        )
    params = load_tclab_params(args.plant)
    what = f"TCLab sketch {params.firmware}, plant {params.name}"
    return _serve(args, lambda: TCLabSimBoard(params, args.clock), what, params.to_dict())


def _serve(args: argparse.Namespace, make_board: Any, what: str, plant: dict[str, Any]) -> int:
    """Serve the board ``make_board()`` builds until a stop signal; print and write its counters."""
    from ..runtime.signals import StopOnSignals
    from ..serialize import write_json

    stop = threading.Event()
    # Ctrl-C, SIGTERM, SIGHUP, SIGQUIT: stop serving, print the counters, exit 130 / 143 (not 0)
    signals = StopOnSignals(lambda _name: stop.set() or True)
    with signals, make_board() as board:
        print(f"board-sim: port {board.port} ({what}, clock {args.clock})", flush=True)
        while not stop.wait(0.2):
            if board.error is not None:  # one line, as every other failure of the CLI
                raise BoardError(f"board-sim: the simulated board stopped: {board.error!r}")
        counters = asdict(board.counters)
    print("board-sim: stopped; " + ", ".join(f"{k} {v}" for k, v in counters.items() if v), file=sys.stderr)
    if args.json:
        write_json(args.json, {"port": board.port, "plant": plant, "counters": counters})
    return signals.exit_code or 0


def _calibrate(args: argparse.Namespace) -> int:
    import statistics

    from ..board.calibration import Calibration, load_calibration, save_calibration, two_point
    from ..board.driver import open_board
    from ..serialize import write_json

    base = load_calibration(args.base) if args.base else Calibration()
    points: list[tuple[float, float]] = []
    to_measure: list[int] = []
    for i, given in enumerate(args.point):
        if len(given) > 2:
            raise ConfigError(f"--point {' '.join(given)}: expected 'T' or 'T CODE'")
        try:
            nums = [float(x) for x in given]
        except ValueError:
            raise ConfigError(f"--point {' '.join(given)}: expected numbers") from None
        points.append((nums[0], nums[1] if len(nums) == 2 else float("nan")))
        if len(nums) == 1:
            to_measure.append(i)
    measured: dict[int, dict[str, float]] = {}
    if to_measure and not args.no_prompt and not (sys.stdin is not None and sys.stdin.isatty()):
        raise ConfigError(
            f"--point {points[to_measure[0]][0]:g}: measuring a point waits for Enter on a terminal, and "
            "stdin is not one; give the ADC code ('--point T CODE') or measure at once with --no-prompt"
        )
    if to_measure:
        with open_board(
            args.device,
            plant=args.plant,
            faults=args.faults,
            clock=args.clock,
            calibration=base,
            **baudrate_kwargs(args),
        ) as b:
            for i in to_measure:
                t = points[i][0]
                if not args.no_prompt:
                    input(
                        f"bring the chip to {t:g} C (check with a reference thermometer), then press Enter "
                    )
                codes = [b.read().adc_code for _ in range(args.samples)]
                mean = statistics.fmean(codes)
                measured[i] = {"mean_code": mean, "std_code": statistics.pstdev(codes), "samples": len(codes)}
                points[i] = (t, mean)
                print(f"point {t:g} C: mean ADC code {mean:.1f} (std {measured[i]['std_code']:.1f})")
    cal, fit = two_point(base, points)
    cal = cal.replace(name=args.out.stem)
    save_calibration(cal, args.out)
    result = {
        "points": [{"t_c": t, "code": c, **measured.get(i, {})} for i, (t, c) in enumerate(points)],
        **fit,
    }
    result["calibration"] = cal.to_dict()
    write_json(args.out.with_suffix(".json"), result)
    print(f"R0 = {cal.r0_ohm:.4f} ohm, A = {cal.a_per_c:.6e} 1/C (B kept at {cal.b_per_c2:.4e})")
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")
    return 0

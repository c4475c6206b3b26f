"""``thermo-casadi gui``: the live window (needs a display; Tk)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from ..errors import ThermoCasadiError
from . import values
from .board_cmd import add_tclab_options, tclab_kwargs
from .options import add_clock_option


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``gui`` command."""
    p = sub.add_parser(
        "gui",
        help="the live window: plots, schedule, tuning, start/stop",
        description="Open the GUI: live temperature / set point and heater voltage / q plots, a schedule "
        "you can edit while it runs, controller and gains set by hand, start / stop / emergency stop, fan "
        "switch. Runs record to --out like 'thermo-casadi run'. The simulated board runs in real time "
        "(--clock realtime, the GUI's default; every other command defaults to lockstep).",
    )
    p.add_argument("--device", default="sim", help="'sim' (default) or a serial port / pyserial URL")
    p.add_argument("--plant", type=Path, help="sim only: plant file (default: paper model 4)")
    p.add_argument("--faults", type=Path, help="sim only: faults file")
    p.add_argument("--program", type=Path, help="PCR program to load (default: hold 55 C)")
    p.add_argument("--model", type=Path, help="model for the controllers (default: paper model 4)")
    p.add_argument(
        "--gains",
        type=Path,
        help="gains.json from 'thermo-casadi tune': the PI gains to start from, and its model unless --model",
    )
    add_tclab_options(p)
    p.add_argument("--out", type=values.folder, default=Path("out/gui"), help="run folders go here (out/gui)")
    # the one exception to the lock-step default: a window is there to be watched
    add_clock_option(p, default="realtime", what="sim")
    p.add_argument("--autostart", action="store_true", help="start the schedule when the window opens")
    p.add_argument("--screenshot", type=Path, help="save a PNG of the window after --screenshot-after s")
    p.add_argument(
        "--screenshot-after",
        type=values.seconds,
        default=5.0,
        help="seconds, from the start of the run with --autostart (5)",
    )
    p.add_argument(
        "--quit-after",
        type=values.positive_seconds,
        help="close the window after this many seconds (counted the same; after the screenshot)",
    )
    p.add_argument("--no-dialogs", action="store_true", help="no message boxes (for automation)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Open the window; returns when it is closed."""
    from ..model import load_model
    from ..pcr.program import load_program

    if not os.environ.get("DISPLAY"):
        raise ThermoCasadiError("no display: set DISPLAY (e.g. run under Xvfb: xvfb-run thermo-casadi gui)")
    from ..gui.app import run_app  # Tk only when a window is wanted
    from ..gui.live import LiveRun

    gains, model, options = start_gains(
        args.device, args.dt, args.gains, load_model(args.model) if args.model else None
    )
    live = LiveRun(
        args.device,
        plant=args.plant,
        faults=args.faults,
        realtime=args.clock == "realtime",
        model=model,
        out_root=args.out,
        program=load_program(args.program) if args.program else None,
        gains=gains,
        law_options=options,
        **tclab_kwargs(args),
    )
    try:
        return run_app(
            live,
            autostart=args.autostart,
            screenshot=args.screenshot,
            screenshot_after_s=args.screenshot_after,
            quit_after_s=args.quit_after,
            dialogs=not args.no_dialogs,
        )
    finally:
        live.close()


def start_gains(
    device: str, dt_s: float | None, gains_file: Path | None, model: Any
) -> tuple[Any, Any, dict[str, Any]]:
    """``(gains or None, model or None, law options)`` the window starts from.

    A ``--gains`` file's gains, model (unless ``--model``) and the options they are
    meant with; with neither ``--gains`` nor ``--model``, the board's shipped default
    controller if its channels name one (a TCLab's), else nothing (tuned on the model).

    Parameters
    ----------
    device, dt_s
        The ``--device`` and a TCLab's ``--dt``.
    gains_file, model
        ``--gains`` and the ``--model`` loaded, if given.

    Returns
    -------
    tuple
        Gains (``None``: tune on the model), the model (``None``: paper model 4), options.
    """
    from ..board.devices import device_channels
    from ..packaged import shipped_file

    if gains_file is None and model is None:
        shipped = device_channels(device, dt_s).default_controller
        gains_file = None if shipped is None else shipped_file(shipped)
    if gains_file is None:
        return None, model, {}
    from ..control.gainsfile import read_gains_json
    from ..control.law import Gains

    data, its_model = read_gains_json(gains_file)
    options = {k: data[k] for k in ("discretisation", "reference_tau_s") if k in data}
    return Gains(float(data["kc"]), float(data["ti_s"])), model or its_model, options

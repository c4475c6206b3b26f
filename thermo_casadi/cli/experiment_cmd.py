"""``thermo-casadi experiment CONFIG --device sim|PORT``: log identification data from a board."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, SafetyTrip
from . import values
from .board_cmd import add_device_options, add_tclab_options, baudrate_kwargs, tclab_kwargs

if TYPE_CHECKING:  # annotations only: the modules load when the command runs
    from ..board.driver import Board, Reading
    from ..channels import Channels
    from ..experiment.config import ExperimentConfig
    from ..experiment.runner import ExperimentResult

SAFETY_STOPS = ("over_temperature", "board_over_temperature", "sensor_fault", "board_reset")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``experiment``."""
    p = sub.add_parser(
        "experiment",
        help="run a step / PRBS / PI test on a board, write a dataset",
        description="Run an experiment file (configs/experiments/) on a board and write "
        "OUT/NAME.csv + NAME.yaml (dataset), NAME.json (summary) and NAME.png. Ctrl-C stops it "
        "with the heater off and the data so far saved.",
    )
    p.add_argument("config", type=Path, help="experiment YAML")
    add_device_options(p)
    add_tclab_options(p)
    p.add_argument(
        "--watchdog",
        type=values.watchdog_seconds,
        default=0.5,
        help="board watchdog timeout in s (0.01 .. 65.535; 0.5)",
    )
    p.add_argument("--out", type=values.folder, help="output folder (default: out/experiments/NAME)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_experiment)


def _progress(
    k: int, n: int, r: Reading, setpoint: float, v_cmd: float, dt: float, channels: Channels | None = None
) -> None:
    import numpy as np

    sp = "" if np.isnan(setpoint) else f"  set {setpoint:6.2f} C"
    if channels is None or channels.input_column == "voltage_v":  # the DAQ board's line, as it was
        u, fan = f"v {r.voltage_v:5.3f} V", f"  fan {'on' if r.fan_on else 'off'}"
    else:
        u, fan = f"{channels.input.name} {r.voltage_v:5.1f} {channels.input.unit}", ""
    print(
        f"  {k * dt:7.2f} / {n * dt:.2f} s  T {r.temperature_c:7.2f} C  {u}{sp}{fan}",
        file=sys.stderr,
        flush=True,
    )


def _experiment(args: argparse.Namespace) -> int:
    from ..board.driver import SHORT_FORMS, open_board
    from ..board.simconfig import load_sim_config
    from ..board.tclab_ports import is_tclab_device
    from ..experiment.config import load_experiment

    config = load_experiment(args.config)
    out: Path = args.out or Path("out") / "experiments" / config.name
    if is_tclab_device(args.device):
        return _experiment_on(_open_tclab(args), config, out, args, None)
    emulated = args.device in SHORT_FORMS
    plant = load_sim_config(args.plant) if emulated else None
    tclab_kwargs(args)  # refuses --dt / --heater2 for the DAQ board
    board = open_board(
        args.device,
        plant=plant if emulated else args.plant,  # a plant for a real port is refused there
        faults=args.faults,
        clock=args.clock,
        calibration=args.calibration,
        watchdog_s=args.watchdog,
        **baudrate_kwargs(args),
    )
    return _experiment_on(board, config, out, args, plant)


def _open_tclab(args: argparse.Namespace) -> Any:
    """A TCLab as the experiment's board (``--dt``, ``--heater2``); the DAQ board's options do not apply."""
    from ..board.tclab_loop import open_tclab_loop

    for flag, value in (
        ("--plant", args.plant),
        ("--faults", args.faults),
        ("--calibration", args.calibration),
    ):
        if value is not None:
            raise ConfigError(
                f"{args.device}: {flag} applies to the DAQ board; a TCLab emulator takes tclabsim://?plant=FILE"
            )
    kw = tclab_kwargs(args)
    return open_tclab_loop(args.device, dt_s=kw.get("dt_s", 1.0), heater2_pct=kw.get("heater2_pct", 0.0))


def _experiment_on(
    board: Any, config: ExperimentConfig, out: Path, args: argparse.Namespace, plant: Any
) -> int:
    """Run ``config`` on the open ``board`` (closed here), write the dataset, say how it ended."""
    from ..channels import channels_of
    from ..experiment.runner import check_input, run_experiment, summary
    from ..safepath import refuse_symlink
    from ..serialize import write_json

    with board:
        channels = channels_of(board)
        check_input(board, config, channels)  # before the first line: one line if it does not fit
        info = getattr(board, "info", None)
        dt_hint = (
            info.sample_period_s
            if info and info.lockstep
            else (config.dt_s if info is not None else channels.dt_s)
        )
        progress = None if args.quiet else (lambda *a: _progress(*a, dt=dt_hint, channels=channels))
        fan = f", fan {config.fan}" if channels.fan else ""  # a TCLab has none
        print(
            f"experiment {config.name} ({config.mode}{fan}) on {board.device}: {config.duration_s:g} s",
            file=sys.stderr,
        )
        result = run_experiment(board, config, progress)
        meta = (
            _meta(config, board, result, args, plant)
            if info is not None
            else _channel_meta(config, board, result)
        )
    csv = _write(result, meta, config, out)
    info = summary(result)
    info.update(files={"csv": csv, "sidecar": csv.with_suffix(".yaml"), "png": csv.with_suffix(".png")})
    info["experiment"] = config.name
    info["fan_policy"] = config.fan
    write_json(refuse_symlink(csv.with_suffix(".json")), info)
    t_range = info["temperature_c"]
    span = (
        f"T {t_range['min']:.2f} .. {t_range['max']:.2f} C"
        if t_range["min"] is not None
        else "no finite temperature (sensor at a rail)"
    )
    print(
        f"{config.name}: {result.stop_reason}, {result.samples} samples, {span}; wrote {csv}, "
        f"{csv.with_suffix('.yaml').name}, {csv.with_suffix('.json').name}, {csv.with_suffix('.png').name}"
        if result.samples
        else f"{config.name}: {result.stop_reason}, no samples"
    )
    if result.error is not None:
        raise result.error
    if result.stop_reason == "interrupted":
        print("thermo-casadi: interrupted; heater off, data saved", file=sys.stderr)
        return 130
    if result.stop_reason in SAFETY_STOPS or result.safety_stop:
        detail = f"{result.stop_detail}; " if result.stop_detail else ""
        raise SafetyTrip(
            result.stop_reason, f"{detail}after {result.samples} samples; heater off, data saved in {csv}"
        )
    return 0


def _head(result: ExperimentResult) -> dict:
    """The first keys of every sidecar: what, which software, the sample time and the clock."""
    from .. import __version__

    return {
        "kind": "experiment",
        "software": f"thermo_casadi {__version__}",
        "dt_s": result.dt_s,
        "clock": result.clock,
    }


def _meta(config: ExperimentConfig, board: Board, result: ExperimentResult, args: Any, plant: Any) -> dict:
    info = board.info
    return {
        **_head(result),
        "fan_policy": config.fan,
        "mode": config.mode,
        "stop_reason": result.stop_reason,
        "experiment": config.to_dict(),
        "board": {
            "device": board.device,
            "firmware": info.firmware if info else None,
            "board_id": info.board_id if info else None,
            "simulated": info.simulated if info else None,
            "watchdog_s": args.watchdog,
            "stats": vars(board.stats),
        },
        "calibration": board.calibration.to_dict(),
        "plant": plant.to_dict() if plant is not None else None,
        "convention": "row k: voltage_v applied from t_s on; temperature_c read at t_s before it acts",
    }


def _channel_meta(config: ExperimentConfig, board: Any, result: ExperimentResult) -> dict:
    """The sidecar of a board with its own channels (a TCLab): input column and unit, sample time, device."""
    channels = board.channels
    lab = board.lab
    emulator = lab.emulator
    return {
        **_head(result),
        "mode": config.mode,
        "stop_reason": result.stop_reason,
        "stop_detail": result.stop_detail or None,
        "input_column": channels.input_column,
        "input_unit": channels.input.unit,
        "output_unit": channels.output.unit,
        "channels": channels.to_dict(),
        "experiment": config.to_dict(),
        "board": {
            "device": board.device,
            "kind": "tclab",
            "firmware": lab.info.version if lab.info else None,
            "heater2_pct": board.heater2_pct,
            "stats": vars(board.stats),
        },
        "plant": emulator.params.to_dict() if emulator is not None else None,
        "convention": (
            f"row k: {channels.input_column} applied from t_s on; temperature_c "
            f"({channels.output.name}) read at t_s after it was set"
        ),
    }


def _write(result: ExperimentResult, meta: dict, config: ExperimentConfig, out: Path) -> Path:
    from ..dataset import Dataset, write_dataset
    from ..safepath import inside

    c = result.columns
    col = result.input_column
    extra = {k: v for k, v in c.items() if k not in ("t_s", col, "temperature_c")}
    if config.pi is None:
        extra.pop("setpoint_c")
    ds = Dataset(c["t_s"], c[col], c["temperature_c"], columns=extra, meta=meta, input_column=col)
    csv = write_dataset(ds, inside(out, f"{config.name}.csv"))  # a name or link cannot leave --out
    if result.samples:
        _plot(result, config, csv.with_suffix(".png"))
    return csv


def _plot(result: ExperimentResult, config: ExperimentConfig, path: Path) -> None:
    from ..plotting import new_figure, save_figure

    c = result.columns
    fig, (ax_t, ax_v) = new_figure(2, 1, width=9, height=6)
    ax_t.plot(c["t_s"], c["temperature_c"], color="tab:blue", lw=1, label="measured temperature")
    if config.pi is not None:
        ax_t.step(c["t_s"], c["setpoint_c"], where="post", color="grey", ls="--", lw=1, label="set point")
    ax_t.set_ylabel("temperature (°C)")
    ax_t.set_title(f"{config.name}: {config.mode.replace('_', ' ')}, fan {config.fan} — {result.stop_reason}")
    ax_t.legend(loc="best")
    from ..channels import column_unit

    col = result.input_column
    name = "heater voltage" if col == "voltage_v" else col.rpartition("_")[0]
    ylabel = "voltage (V)" if col == "voltage_v" else f"{name} ({column_unit(col)})"
    ax_v.step(c["t_s"], c[col], where="post", color="tab:red", lw=1, label=f"{name} (applied)")
    if "fan" in c:
        ax_v.fill_between(
            c["t_s"],
            0,
            c["fan"] * max(0.2, float(c[col].max()) * 0.1),
            step="post",
            color="tab:cyan",
            alpha=0.4,
            label="fan on",
        )
    ax_v.set_xlabel("time (s)")
    ax_v.set_ylabel(ylabel)
    ax_v.legend(loc="best")
    save_figure(fig, path)

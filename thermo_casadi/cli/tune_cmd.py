"""``thermo-casadi tune [CONFIG]``: ITSE tuning of the linearizing PI (paper eqs. 22-24)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError
from .choices import DISCRETISATIONS, TUNE_SOLVERS

if TYPE_CHECKING:  # annotations only: the modules load when the command runs
    from ..control.tuning import SweepPoint, TuneOptions
    from ..model import HammersteinModel
from . import values

TUNE_KEYS = (
    "model",
    "tau_s",
    "dt_s",
    "horizon_s",
    "discretisation",
    "solver",
    "start",
    "sweep_tau_s",
    "sweep_horizon_s",
    "reference_tau_s",
)
#: The paper's result for model 4, tau 0.2 s, dt 0.055 s (shown on the horizon plot).
PAPER_GAINS = (0.2107, 0.2242)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``tune`` command."""
    p = sub.add_parser(
        "tune",
        help="ITSE-tune the PI against a desired response; write gains.json + PNG",
        description="Minimise ITSE = sum t (y_d - y)^2 dt for a unit set-point step on the model's linear "
        "part over kc and ti (paper eqs. 22-24). Options on the command line override the config file.",
    )
    p.add_argument("config", nargs="?", type=Path, help="tune YAML (keys: " + ", ".join(TUNE_KEYS) + ")")
    p.add_argument("--model", type=Path, help="model YAML (default: paper model 4)")
    p.add_argument("--tau", type=values.positive_seconds, help="desired time constant tau in s (default 0.2)")
    p.add_argument(
        "--dt", type=values.positive_seconds, help="sample time in s (default: the model's, 0.055)"
    )
    p.add_argument(
        "--horizon",
        type=values.positive_seconds,
        help="ITSE horizon in s (default 1.25: reproduces the paper)",
    )
    p.add_argument("--discretisation", choices=DISCRETISATIONS, help="integral updated before/after output")
    p.add_argument("--solver", choices=TUNE_SOLVERS, help="lm (default) or ipopt")
    p.add_argument("--start", nargs=2, type=float, metavar=("KC", "TI"), help="initial guess (0.1 0.5)")
    p.add_argument(
        "--sweep-tau",
        nargs="+",
        type=values.positive_seconds,
        metavar="TAU",
        help="also tune these taus: tradeoff.json/png",
    )
    p.add_argument(
        "--sweep-horizon",
        nargs="+",
        type=values.positive_seconds,
        metavar="H",
        help="also tune these horizons: horizon.json/png",
    )
    p.add_argument(
        "--out", type=values.folder, default=Path("out/tune"), help="output folder (default out/tune)"
    )
    p.set_defaults(func=run)


def _options(args: argparse.Namespace) -> tuple[HammersteinModel, Path | None, TuneOptions, dict[str, Any]]:
    from ..config import ConfigReader
    from ..control.checks import check_model_for_control
    from ..control.pi import DISCRETISATIONS
    from ..control.tuning import SOLVERS, TuneOptions
    from ..model import default_model, load_model

    reader = ConfigReader.from_file(args.config, "tune") if args.config else ConfigReader({}, source=None)
    reader.check_keys(TUNE_KEYS)
    model_path = args.model or reader.path("model", None, kind="models")
    model = load_model(model_path) if model_path else default_model()
    check_model_for_control(model, str(model_path or ""))
    fields: dict[str, Any] = {
        "tau_s": reader.number("tau_s", 0.2, minimum=0, exclusive_minimum=True),
        "dt_s": reader.number("dt_s", model.dt_s, minimum=0, exclusive_minimum=True),
        "horizon_s": reader.number("horizon_s", 1.25, minimum=0, exclusive_minimum=True),
        "discretisation": reader.choice("discretisation", DISCRETISATIONS, "before"),
        "solver": reader.choice("solver", SOLVERS, "lm"),
    }
    if reader.has("start"):
        start = reader.number_list("start")
        if len(start) != 2 or min(start) <= 0:
            raise reader.error("start", reader.raw("start"), "[kc, ti_s], two numbers > 0")
        fields["start"] = tuple(start)
    for key, flag in (("tau_s", "tau"), ("dt_s", "dt"), ("horizon_s", "horizon")):
        value = getattr(args, flag)
        if value is not None:
            if not value > 0:
                raise ConfigError(f"--{flag} {value!r}: expected a number > 0")
            fields[key] = value
    for key in ("discretisation", "solver"):
        if getattr(args, key) is not None:
            fields[key] = getattr(args, key)
    if args.start is not None:
        if min(args.start) <= 0:
            raise ConfigError(f"--start {args.start}: expected kc and ti both > 0")
        fields["start"] = tuple(args.start)
    sweeps = {
        "tau": args.sweep_tau or (reader.number_list("sweep_tau_s") if reader.has("sweep_tau_s") else None),
        "horizon": args.sweep_horizon
        or (reader.number_list("sweep_horizon_s") if reader.has("sweep_horizon_s") else None),
    }
    for name, listed in sweeps.items():
        if listed is not None and (not listed or min(listed) <= 0):
            raise ConfigError(f"sweep of {name} = {listed!r}: expected a list of numbers > 0")
    if reader.has("reference_tau_s"):  # not tuned: written into gains.json for the law built from it
        sweeps["reference_tau_s"] = reader.number("reference_tau_s", minimum=0, exclusive_minimum=True)
    return model, model_path, TuneOptions(**fields), sweeps


def _point_json(p: SweepPoint) -> dict[str, Any]:
    return {
        "tau_s": p.result.options.tau_s,
        "horizon_s": p.result.options.horizon_s,
        "kc": p.result.kc,
        "ti_s": p.result.ti_s,
        "itse": p.result.itse,
        "rise_time_s": p.rise_time_s,
        "overshoot": p.overshoot,
        "gain_margin": p.margins.gain_margin,
        "phase_margin_deg": p.margins.phase_margin_deg,
        "crossover_rad_s": p.margins.crossover_rad_s,
        "sensitivity_peak": p.margins.sensitivity_peak,
    }


def run(args: argparse.Namespace) -> int:
    """Tune, write ``gains.json`` and ``gains.png`` (plus the sweeps asked for)."""
    from ..control.margins import loop_margins
    from ..control.plots import plot_horizon, plot_tau_tradeoff, plot_tuning
    from ..control.tuning import sweep, tune_itse
    from ..serialize import write_json

    model, model_path, options, sweeps = _options(args)
    result = tune_itse(model, options)
    out: Path = args.out
    model_entry = {"path": str(model_path) if model_path else None, **model.to_dict()}
    gains = result.to_dict(model=model_entry)
    if sweeps.get("reference_tau_s") is not None:
        gains["reference_tau_s"] = sweeps["reference_tau_s"]
    write_json(out / "gains.json", gains)
    plot_tuning(model, result, out / "gains.png")
    m = loop_margins(model, result.kc, result.ti_s, options.dt_s, options.discretisation)
    print(
        f"ITSE tuning of {model.name}: tau {options.tau_s:g} s, dt {options.dt_s:g} s, horizon "
        f"{options.horizon_s:g} s ({options.n_samples} samples), integral {options.discretisation}, "
        f"solver {options.solver}"
    )
    print(
        f"  kc = {result.kc:.4f}, ti = {result.ti_s:.4f} s, ki = {result.kc / result.ti_s:.4f} 1/s, "
        f"ITSE = {result.itse:.4e}  ({result.iterations} iterations, {result.wall_s * 1e3:.1f} ms)"
    )
    print(
        f"  linear loop: gain margin {m.gain_margin:.3g}, phase margin {m.phase_margin_deg:.1f} deg, "
        f"Ms {m.sensitivity_peak:.3f}"
    )
    written = [out / "gains.json", out / "gains.png"]
    if sweeps["tau"]:
        points = sweep(model, options, taus_s=sorted(sweeps["tau"]))
        write_json(out / "tradeoff.json", {"base": options, "points": [_point_json(p) for p in points]})
        plot_tau_tradeoff(points, out / "tradeoff.png")
        written += [out / "tradeoff.json", out / "tradeoff.png"]
        print("  tau (s)  kc      ti (s)  rise (s)  GM     PM (deg)  Ms")
        for p in points:
            print(
                f"  {p.result.options.tau_s:<7.3g}  {p.result.kc:<6.4f}  {p.result.ti_s:<6.4f}  "
                f"{p.rise_time_s:<8.3f}  {p.margins.gain_margin:<5.3g}  {p.margins.phase_margin_deg:<8.1f}  "
                f"{p.margins.sensitivity_peak:.3f}"
            )
    if sweeps["horizon"]:
        points = sweep(model, options, horizons_s=sorted(sweeps["horizon"]))
        write_json(out / "horizon.json", {"base": options, "points": [_point_json(p) for p in points]})
        paper = (
            PAPER_GAINS if abs(options.tau_s - 0.2) < 1e-12 and abs(options.dt_s - 0.055) < 1e-12 else None
        )
        plot_horizon(points, paper, out / "horizon.png", chosen_s=options.horizon_s)
        written += [out / "horizon.json", out / "horizon.png"]
    print("wrote " + ", ".join(map(str, written)))
    return 0

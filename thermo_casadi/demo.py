"""The whole workflow on a (simulated) chip, the way it runs on a real one.

experiment -> identify -> tune -> codegen -> PCR runs -> comparison and summary.

The pipeline learns the chip from its own experiments: it never reads the
plant's parameters (only the board's own limits, as a host knows its supply).
The truth is looked up only afterwards, for the summary's "identified vs
truth" line, and only when the plant is a Hammerstein model.

The experiment and programs are defined here, in code, so the demo works from
an installed package; ``tests/test_demo.py`` checks that they equal the
shipped ``configs/experiments/pi_identification.yaml`` and
``configs/pcr/paper_fig10.yaml``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .board.simconfig import SimConfig, load_sim_config
from .config import ConfigReader
from .control.law import Gains
from .control.presets import build_named
from .control.tuning import TuneOptions, tune_itse
from .dataset import Dataset, write_dataset
from .errors import IdentificationError
from .experiment.config import ExperimentConfig, experiment_from_reader
from .identify import FitOptions, Job, ModelSpec, Selection, run_job
from .identify.board_data import experiment_dataset
from .identify.network_fit import fit_network, write_network_outputs
from .model import Structure, save_model
from .pcr.program import Program, program_from_dict
from .pcr.report import plot_comparison
from .pcr.runlog import read_run_log
from .runtime.prepare import PreparedController, compile_prepared, prepare_controller
from .serialize import write_json
from .session import Session

#: Estimation record: a rough PI on v^2 with set-point steps and a PRBS dither.
IDENTIFICATION_EXPERIMENT: dict[str, Any] = {
    "name": "pi_identification",
    "description": "PI on v^2 with set-point steps 55 -> 95 -> 72 -> 55 -> 85 -> 60 C and a PRBS dither",
    "duration_s": 120,
    "dt_s": 0.055,
    "fan": "always_on",
    "max_temperature_c": 110,
    "pi": {
        "kc_v2_per_c": 0.2,
        "ti_s": 0.4,
        "setpoints": [[0, 55], [20, 95], [40, 72], [60, 55], [80, 85], [100, 60]],
        "dither": {"amplitude_v2": 0.4, "bit_s": 0.22, "seed": 3},
    },
}
#: Validation record: other set points, another dither sequence.
VALIDATION_EXPERIMENT: dict[str, Any] = {
    **IDENTIFICATION_EXPERIMENT,
    "name": "pi_validation",
    "description": "PI on v^2 with set-point steps 60 -> 90 -> 50 -> 75 C and another PRBS dither",
    "duration_s": 80,
    "pi": {
        "kc_v2_per_c": 0.2,
        "ti_s": 0.4,
        "setpoints": [[0, 60], [20, 90], [40, 50], [60, 75]],
        "dither": {"amplitude_v2": 0.4, "bit_s": 0.22, "seed": 11},
    },
}
#: A record with the fan off, for the thermal network: with the fan in one state only, T1 alone
#: cannot separate C1, C2, G12, G1a, G2a (four transfer-function coefficients for five unknowns).
FAN_OFF_EXPERIMENT: dict[str, Any] = {
    **IDENTIFICATION_EXPERIMENT,
    "name": "pi_fan_off",
    "description": "the estimation PI and set points with the fan off (for the network fan factor)",
    "duration_s": 60,
    "fan": "off",
}
#: The set points of the paper's Figs. 10-12 (configs/pcr/paper_fig10.yaml).
FIG10_PROGRAM: dict[str, Any] = {
    "name": "paper Fig. 10 set points",
    "description": "from room temperature to 55 C, then 95, 55, 72, 95, 72, 55 C, 10 s each",
    "stages": [
        {"name": "start", "steps": [{"name": "preheat", "temperature_c": 55, "hold_s": 10}]},
        {
            "name": "steps",
            "steps": [
                {"name": "denature", "temperature_c": 95, "hold_s": 10},
                {"name": "anneal", "temperature_c": 55, "hold_s": 10},
                {"name": "extend", "temperature_c": 72, "hold_s": 10},
                {"name": "denature", "temperature_c": 95, "hold_s": 10},
                {"name": "extend", "temperature_c": 72, "hold_s": 10},
                {"name": "anneal", "temperature_c": 55, "hold_s": 10},
            ],
        },
    ],
}
#: A short PCR: 10 cycles of 95 / 55 / 72 C with short holds.
SHORT_PCR_PROGRAM: dict[str, Any] = {
    "name": "short PCR (10 cycles)",
    "description": "95 C 30 s; 10 x (95 C 5 s, 55 C 10 s, 72 C 10 s); 72 C 30 s",
    "stages": [
        {"name": "initial denaturation", "steps": [{"name": "denature", "temperature_c": 95, "hold_s": 30}]},
        {
            "name": "cycling",
            "cycles": 10,
            "steps": [
                {"name": "denature", "temperature_c": 95, "hold_s": 5},
                {"name": "anneal", "temperature_c": 55, "hold_s": 10},
                {"name": "extend", "temperature_c": 72, "hold_s": 10},
            ],
        },
        {"name": "final", "steps": [{"name": "final extension", "temperature_c": 72, "hold_s": 30}]},
    ],
}
#: Structures the demo fits (heater power from the film's resistance, and the paper's models 3-5).
DEMO_STRUCTURES = (
    ("power_m1", Structure(n=2, m=1, input="power")),
    ("v2_m1", Structure(n=2, m=1, input="v2")),
    ("v2_m2", Structure(n=2, m=2, input="v2")),
    ("v2_m3", Structure(n=2, m=3, input="v2")),
)
COMMERCIAL_RATE_C_PER_S = 3.0
#: Controllers run on Fig. 10's set points for the comparison (Figs. 10-12 as one figure).
COMPARED = ("default", "paper", "paper_no_antiwindup", "linear_pi", "mpc")


@dataclass(frozen=True)
class DemoResult:
    """Where everything went, and the summary printed at the end."""

    out_dir: Path
    summary: dict[str, Any]
    text: str


def _experiment(config: dict[str, Any], name: str, duration_s: float | None) -> ExperimentConfig:
    data = dict(config)
    if duration_s is not None:
        data["duration_s"] = duration_s
    return experiment_from_reader(ConfigReader(data, source=f"<demo {name}>"), name=name)


def _record(plant: SimConfig, config: ExperimentConfig, seed_offset: int) -> Dataset:
    """Run one experiment on a fresh simulated chip (its own noise realisation)."""
    return experiment_dataset(config, plant, seed=plant.seed + seed_offset)


def run_demo(
    out_dir: str | Path = "out/demo",
    plant: str | Path | None = None,
    *,
    experiment_s: float | None = None,
    pcr_cycles: int | None = None,
    compare: bool = True,
    network: bool = True,
    say: Callable[[str], None] = print,
) -> DemoResult:
    """Run the whole pipeline on the simulated board and write every step's artefacts.

    Parameters
    ----------
    out_dir
        Output folder: ``01_experiment`` .. ``06_compare`` and ``summary.json``.
    plant
        Plant YAML of the simulated board (default: paper model 4).
    experiment_s
        Shorten the experiments (tests); default: 120 s and 80 s.
    pcr_cycles
        Cycles of the short PCR program (default 10).
    compare
        Also run the paper's PI, without anti-windup, and the linear PI on Fig. 10.
    network
        Also record with the fan off and fit the gray-box thermal network.
    say
        Where progress lines go.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    plant_config = load_sim_config(plant)
    timings: dict[str, float] = {}

    def stage(name: str, t0: float) -> None:
        timings[name] = time.perf_counter() - t0

    # 1. experiments on the chip
    t0 = time.perf_counter()
    say(f"[1/6] experiments on the simulated chip ({plant_config.name})")
    est = _record(plant_config, _experiment(IDENTIFICATION_EXPERIMENT, "pi_identification", experiment_s), 0)
    val_s = None if experiment_s is None else max(20.0, 0.7 * experiment_s)
    val = _record(plant_config, _experiment(VALIDATION_EXPERIMENT, "pi_validation", val_s), 1)
    fan_s = None if experiment_s is None else max(20.0, 0.5 * experiment_s)
    fan_off = (
        _record(plant_config, _experiment(FAN_OFF_EXPERIMENT, "pi_fan_off", fan_s), 2) if network else None
    )
    write_dataset(est, out / "01_experiment" / "estimation.csv")
    write_dataset(val, out / "01_experiment" / "validation.csv")
    if fan_off is not None:
        write_dataset(fan_off, out / "01_experiment" / "fan_off.csv")
    stage("experiment", t0)

    # 2. identification (the records start at ambient: initial state zero, ambient estimated)
    t0 = time.perf_counter()
    say("[2/6] identification: prediction-error fits of three structures (LM)")
    job = Job(
        name="demo",
        estimation=(est,),
        validation=(val,),
        models=tuple(ModelSpec(name, s) for name, s in DEMO_STRUCTURES),
        options=FitOptions(initial_state="zero", ambient_c=None, solver="lm"),
        selection=Selection(rule="simplest", within_percent=5.0, metric="validation"),
    )
    job_result = run_job(job, out / "02_identify")
    chosen = next(r for r in job_result.results if r.name == job_result.selected)
    say(job_result.table)
    selected, model = job_result.selected, chosen.model
    net_result, net_error = None, None
    if fan_off is not None:
        say("      gray-box thermal network (CasADi RK4 integrator under mapaccum), fan on + fan off records")
        power = next((r.model for r in job_result.results if r.structure.input == "power"), None)
        try:
            net_result = fit_network([est, fan_off], validation=[val], start_model=power, name="network")
            write_network_outputs(net_result, out / "02_identify" / "network")
        except IdentificationError as exc:
            net_error = str(exc)
            say(f"      network: not fitted ({exc})")
        if net_result is not None:
            say("      " + _network_line(net_result))
            # the network has 7 free parameters: selected only if clearly better on validation (5 %)
            if net_result.validation[0]["ise_c2s"] < 0.95 * chosen.validation[0]["ise_c2s"]:
                selected, model = "network", net_result.power_model()
    model = model.replace(dt_s=est.dt_s, name=f"demo_{selected}")
    save_model(model, out / "02_identify" / "selected_model.yaml")
    say(f"      selected: {selected}")
    stage("identify", t0)

    # 3. ITSE tuning on the identified model
    t0 = time.perf_counter()
    say("[3/6] ITSE tuning (tau 0.2 s, horizon 1.25 s)")
    tuned = tune_itse(model, TuneOptions(dt_s=model.dt_s))
    write_json(out / "03_tune" / "gains.json", tuned.to_dict(model=model.to_dict()))
    gains = Gains(tuned.kc, tuned.ti_s)
    stage("tune", t0)

    # 4. code generation of the default controller (compiled once, run below)
    t0 = time.perf_counter()
    say("[4/6] C code generation and compilation of the controller")
    with Session.open("sim", plant=plant_config) as session:
        v_max = session.v_max
    prepared: dict[str, PreparedController] = {}
    for law in COMPARED if compare else ("default",):
        if law == "mpc":  # its own QP on the identified model; no PI gains
            prepared[law] = prepare_controller("mpc", out / "04_codegen" / law, model=model, v_max=v_max)
            continue
        ctl = build_named(law, model, gains, v_max)
        prepared[law] = compile_prepared(
            ctl, out / "04_codegen" / law, law, {"gains_file": "03_tune/gains.json"}
        )
    stage("codegen", t0)

    # 5. PCR runs with the compiled default controller
    t0 = time.perf_counter()
    say("[5/6] PCR runs on the simulated board")
    short = dict(SHORT_PCR_PROGRAM)
    if pcr_cycles is not None:
        short = {**short, "stages": [dict(s) for s in short["stages"]]}
        short["stages"][1]["cycles"] = pcr_cycles
        short["name"] = f"short PCR ({pcr_cycles} cycles)"
    programs: dict[str, Program] = {
        "fig10": program_from_dict(FIG10_PROGRAM, source="<demo fig10>"),
        "short_pcr": program_from_dict(short, source="<demo short PCR>"),
    }
    runs: dict[str, Any] = {}
    for key, program in programs.items():
        with Session.open("sim", plant=plant_config) as session:
            result = session.run(
                program, prepared["default"], out_dir=out / "05_runs" / key, final_hold_s=5.0
            )
        runs[key] = _run_summary(program, result)
        say(f"      {program.name}: {result.status}, {_rates(result.metrics['run'])}")
    stage("runs", t0)

    # 6. the paper's controllers on the same set points, side by side
    t0 = time.perf_counter()
    compared: dict[str, Any] = {}
    if compare:
        say("[6/6] Fig. 10 with the paper's PI, without anti-windup, the linear PI and the MPC")
        logs = [("default (ours)", read_run_log(out / "05_runs" / "fig10" / "log.csv"))]
        compared["default"] = runs["fig10"]["metrics"]
        for law in COMPARED[1:]:
            with Session.open("sim", plant=plant_config) as session:
                result = session.run(
                    programs["fig10"], prepared[law], out_dir=out / "06_compare" / law, final_hold_s=5.0
                )
            compared[law] = _run_summary(programs["fig10"], result)["metrics"]
            logs.append((law, read_run_log(out / "06_compare" / law / "log.csv")))
        plot_comparison(
            logs,
            out / "06_compare" / "compare.png",
            "Fig. 10 set points: our default controller vs the paper's Figs. 10-12, and the MPC",
        )
    stage("compare", t0)

    truth = plant_config.model if plant_config.kind == "hammerstein" else None
    network_summary: dict[str, Any] | None = None
    if net_result is not None:
        network_summary = {
            "estimated": net_result.estimated,
            "std": net_result.std,
            "validation_ise_c2s": net_result.validation[0]["ise_c2s"],
            "validation_rmse_c": net_result.validation[0]["rmse_c"],
        }
        if plant_config.network is not None:  # looked up only now, for the comparison
            network_summary["truth"] = network_truth(plant_config.network)
    elif net_error:
        network_summary = {"error": net_error}
    summary = {
        "plant": plant_config.name,
        "identified": {
            "structure": model.structure.to_dict(),
            "params": dict(model.params),
            "ambient_c": model.ambient_c,
            "poles_per_s": [float(p.real) for p in model.poles()],
            "zeros_per_s": [float(z.real) for z in model.zeros()],
            "dc_gain": model.dc_gain(),
            "selected": selected,
            "validation_rmse_c": (
                net_result.validation[0]["rmse_c"]
                if selected == "network" and net_result
                else chosen.validation[0]["rmse_c"]
            ),
        },
        "network": network_summary,
        "truth": None
        if truth is None
        else {
            "structure": truth.structure.to_dict(),
            "params": dict(truth.params),
            "ambient_c": truth.ambient_c,
            "poles_per_s": [float(p.real) for p in truth.poles()],
            "dc_gain": truth.dc_gain(),
        },
        "gains": {"kc": gains.kc, "ti_s": gains.ti_s, "ki": gains.ki},
        "runs": runs,
        "compare_fig10": compared,
        "wall_s": {**timings, "total": time.perf_counter() - t_start},
    }
    write_json(out / "summary.json", summary)
    text = format_summary(summary)
    (out / "summary.txt").write_text(text + "\n", encoding="utf-8")
    say(text)
    return DemoResult(out, summary, text)


def network_truth(params: Any) -> dict[str, float]:
    """The plant's network parameters under the names the fit uses (summary only)."""
    return {
        "C1_j_per_k": params.C1_j_per_k,
        "C2_j_per_k": params.C2_j_per_k,
        "G12_w_per_k": params.G12_w_per_k,
        "G1a_w_per_k": params.G1a_w_per_k,
        "G2a_w_per_k": params.G2a_w_per_k,
        "fan_factor": params.fan_factor,
        "ambient_c": params.ambient_c,
    }


def _network_line(result: Any) -> str:
    est = ", ".join(f"{k}={v:.4g}+-{result.std[k]:.2g}" for k, v in result.estimated.items())
    val = result.validation[0] if result.validation else {}
    return f"network: {est}; validation RMSE {val.get('rmse_c', float('nan')):.4f} C"


def _rates(run: dict[str, Any]) -> str:
    def f(key: str, fmt: str) -> str:
        return "-" if run.get(key) is None else fmt.format(run[key])

    return (
        f"heating {f('mean_heating_c_per_s', '{:+.1f}')} C/s, cooling {f('mean_cooling_c_per_s', '{:+.1f}')}"
        f" C/s, overshoot {f('worst_overshoot_c', '{:.2f}')} C, error 3 s after a step "
        f"{f('worst_error_after_s_c', '{:.3f}')} C, settling / minimum time "
        f"{f('mean_time_ratio', '{:.2f}')} mean, {f('worst_time_ratio', '{:.2f}')} worst"
    )


def _run_summary(program: Program, result: Any) -> dict[str, Any]:
    run = result.metrics["run"]
    block = program.estimate_duration_s(COMMERCIAL_RATE_C_PER_S, COMMERCIAL_RATE_C_PER_S, start_c=25.0)
    return {
        "status": result.status,
        "folder": str(result.out_dir),
        "run_time_s": run["total_time_s"],
        "block_cycler_estimate_s": block,
        "metrics": {
            k: run.get(k)
            for k in (
                "mean_heating_c_per_s",
                "mean_cooling_c_per_s",
                "worst_overshoot_c",
                "worst_hold_error_c",
                "worst_error_after_s_c",
                "total_time_s",
                "energy_j",
                "mean_time_ratio",
                "worst_time_ratio",
            )
        },
    }


def format_summary(summary: dict[str, Any]) -> str:
    """The human-readable summary printed at the end of the demo."""
    ident, truth = summary["identified"], summary["truth"]
    lines = ["", "== thermo_casadi demo: summary =="]
    lines.append(
        f"plant: {summary['plant']}  (identified structure {ident['selected']}: "
        f"n={ident['structure']['n']}, m={ident['structure']['m']}, u={ident['structure']['input']})"
    )
    lines.append(
        "identified: "
        + ", ".join(f"{k}={v:.4g}" for k, v in ident["params"].items())
        + f", ambient {ident['ambient_c']:.2f} C; poles "
        + ", ".join(f"{p:.3f}" for p in ident["poles_per_s"])
        + f" 1/s; DC gain {ident['dc_gain']:.3f}"
    )
    net = summary.get("network")
    if net and "estimated" in net:
        truth_net = net.get("truth") or {}
        lines.append(
            "network:    "
            + ", ".join(
                f"{k}={v:.4g}+-{net['std'][k]:.2g}"
                + (f" (truth {truth_net[k]:.4g})" if k in truth_net else "")
                for k, v in net["estimated"].items()
            )
        )
    if truth:
        lines.append(
            "truth:      "
            + ", ".join(f"{k}={v:.4g}" for k, v in truth["params"].items())
            + f", ambient {truth['ambient_c']:.2f} C; poles "
            + ", ".join(f"{p:.3f}" for p in truth["poles_per_s"])
            + f" 1/s; DC gain {truth['dc_gain']:.3f}"
        )
    g = summary["gains"]
    lines.append(
        f"ITSE gains: kc {g['kc']:.4f}, ti {g['ti_s']:.4f} s (paper: 0.2107, 0.2242 s on its model 4)"
    )
    for key, run in summary["runs"].items():
        m = run["metrics"]
        lines.append(f"{key:9s}: {run['status']}, {_rates(m)}")
        chip, block = run["run_time_s"], run["block_cycler_estimate_s"]
        lines.append(
            f"{'':9s}  run time {chip:.0f} s on the chip vs ~{block:.0f} s on a "
            f"{COMMERCIAL_RATE_C_PER_S:g} C/s block cycler ({block / max(chip, 1e-9):.1f}x)"
        )
    if summary["compare_fig10"]:
        lines.append("Fig. 10 set points, controller by controller:")
        for law, m in summary["compare_fig10"].items():
            lines.append(f"  {law:20s} {_rates(m)}")
    lines.append(f"wall time {summary['wall_s']['total']:.1f} s")
    return "\n".join(lines)

"""Issue 13's targets on the thermal-network plants, measured from the demo's own log.csv.

For each plant: ``thermo-casadi demo --plant PLANT --out DIR`` (unless ``--reuse``) learns the
chip from its experiments, tunes, generates C and runs ``configs/pcr/paper_fig10.yaml``'s set
points; this script then reads ``DIR/05_runs/fig10/log.csv`` (and the MPC's
``DIR/06_compare/mpc/log.csv``), recomputes every figure from the log, and prints:

* validation ISE of the selected model over the noise floor ``N sigma^2`` (target <= 1.5);
* per transition: settling (+-0.5 C, measured) over the minimum time on the true plant from its
  actual state at the change, with the controller's preview (target <= 1.25);
* the largest noise-free error from the minimum time + 1 s to the end of the hold (<= 0.1 C) and
  the noise-free overshoot (<= 0.3 C). The noise-free temperature is the plant file's own
  integrator replayed on the logged heater voltages and fan states (the plant is deterministic;
  the replay matches the logged temperatures to the sensor noise).

Usage::

    python scripts/network_targets.py [--reuse] [--out out/targets] [PLANT.yaml ...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from thermo_casadi.board.simconfig import load_sim_config  # noqa: E402
from thermo_casadi.pcr.limits_basis import true_plant_basis  # noqa: E402
from thermo_casadi.pcr.metrics import run_metrics  # noqa: E402
from thermo_casadi.pcr.runlog import read_run_log  # noqa: E402
from thermo_casadi.pcr.runner import add_limit_ratios  # noqa: E402

PLANTS = ("configs/plants/chip_network.yaml", "configs/plants/chip_network_50ohm.yaml")
MPC_PREVIEW = 50  # the MPC's horizon (MpcSettings.horizon): the samples of program it sees ahead


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def measure(log_path: Path, plant_file: str, preview: int) -> dict:
    """Metrics of one run, recomputed from its log.csv on the true plant."""
    sim = load_sim_config(REPO / plant_file)
    log = read_run_log(log_path)
    metrics = run_metrics(log)
    add_limit_ratios(metrics, true_plant_basis(sim, sim.v_max_v, sim.dt_s, preview, 0.01), log)
    return metrics


def report(plant_file: str, out: Path) -> bool:
    """Print the figures of one plant; True when every target is met."""
    sim = load_sim_config(REPO / plant_file)
    summary = json.loads((out / "summary.json").read_text())
    ident = summary["identified"]
    ratio_ise = (ident["validation_rmse_c"] / sim.noise_std_c) ** 2
    ok = ratio_ise <= 1.5
    print(f"\n== {sim.name} ({plant_file}) -- demo folder {out}")
    print(
        f"selected model: {ident['selected']} ({ident['structure']['input']} input); validation ISE / "
        f"noise floor N sigma^2 = {ratio_ise:.3f}  (target <= 1.5: {_met(ratio_ise <= 1.5)})"
    )
    runs = [("default", out / "05_runs" / "fig10" / "log.csv", 0)]
    if (out / "06_compare" / "mpc" / "log.csv").exists():
        runs.append(("mpc", out / "06_compare" / "mpc" / "log.csv", MPC_PREVIEW))
    for law, path, preview in runs:
        m = measure(path, plant_file, preview)
        print(f"  {law} (preview {preview} samples), from {path.relative_to(out)}:")
        print("    transition     settle_s  min_s   ratio  err(min+1s)_c  overshoot_c")
        for t in m["transitions"]:
            if t["warmup"] or t.get("min_time_s") is None:
                continue
            print(
                f"    {t['from_c']:4.0f} -> {t['to_c']:4.0f}  {t['settle_s']:7.3f}  {t['min_time_s']:5.3f}  "
                f"{t['time_ratio']:5.2f}  {t['true_error_after_min_1s_c']:12.3f}  "
                f"{t['true_overshoot_c']:10.3f}"
            )
        run = m["run"]
        checks = {
            "settle / min <= 1.25": run["worst_time_ratio"] <= 1.25,
            "error from min+1 s <= 0.1 C": run["worst_true_error_after_min_1s_c"] <= 0.1,
            "overshoot <= 0.3 C": run["worst_true_overshoot_c"] <= 0.3,
        }
        print(
            f"    worst: ratio {run['worst_time_ratio']:.3f}, error "
            f"{run['worst_true_error_after_min_1s_c']:.3f} C, overshoot "
            f"{run['worst_true_overshoot_c']:.3f} C -> "
            + ", ".join(f"{k}: {_met(v)}" for k, v in checks.items())
        )
        if law == "default":
            ok = ok and all(checks.values())
    return ok


def main() -> int:
    """Run (or reuse) the demo on each plant and print the targets."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plants", nargs="*", default=list(PLANTS))
    ap.add_argument("--out", default="out/targets", help="parent folder of the demo runs")
    ap.add_argument("--reuse", action="store_true", help="read existing demo folders instead of running")
    args = ap.parse_args()
    all_ok = True
    for plant in args.plants:
        out = Path(args.out) / Path(plant).stem
        if not args.reuse:
            cmd = [sys.executable, "-m", "thermo_casadi", "demo", "--plant", plant, "--out", str(out)]
            subprocess.run(cmd, check=True, cwd=REPO, stdout=subprocess.DEVNULL)
        all_ok = report(plant, out) and all_ok
    print("\nall targets met" if all_ok else "\nsome targets NOT met (see above)")
    return 0 if all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

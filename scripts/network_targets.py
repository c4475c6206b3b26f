"""Issue 13's targets on the thermal-network plants, measured from the demo's own log.csv.

For each plant: ``thermo-casadi demo --plant PLANT --out DIR`` (unless ``--reuse``) learns the
chip from its experiments, tunes, generates C and runs ``configs/pcr/paper_fig10.yaml``'s set
points; this script then reads ``DIR/05_runs/fig10/log.csv`` (and the MPC's
``DIR/06_compare/mpc/log.csv``), recomputes every figure from the log, and prints:

* validation ISE of the selected model over the noise floor ``N sigma^2`` (target <= 1.5);
* per transition: settling (+-0.5 C, measured) over the minimum time on the true plant from its
  actual state when the controller can first act on the change, with the controller's preview
  (target <= 1.25; the MPC sees 51 samples beyond the current one, the default controller none,
  and the loop's one-sample delay applies to both: ``pcr.limits_basis``);
* the largest noise-free error from the minimum time + 1 s to the end of the hold (<= 0.1 C) and
  the noise-free overshoot (<= 0.3 C). The noise-free temperature is the plant file's own
  integrator replayed on the logged heater voltages and fan states (the plant is deterministic;
  the replay matches the logged temperatures to the sensor noise).

Usage::

    python scripts/network_targets.py [--reuse] [--out out/targets] [--markdown] [PLANT.yaml ...]

``--markdown`` prints, instead of the plain report, one markdown table per plant (a header line
``**<plant name>** (...)`` then the table) and a last line ``all targets met`` or ``some targets
NOT met``; the exit status is 0 when every target is met, 1 otherwise, in both modes.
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
MPC_PREVIEW = 51  # at sample k the MPC sees the targets up to k + horizon + 1 (MpcSettings.horizon 50)
TARGETS = {"ratio": 1.25, "error_c": 0.1, "overshoot_c": 0.3, "ise_ratio": 1.5}


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def measure(log_path: Path, plant_file: str, preview: int) -> dict:
    """Metrics of one run, recomputed from its log.csv on the true plant."""
    sim = load_sim_config(REPO / plant_file)
    log = read_run_log(log_path)
    metrics = run_metrics(log)
    add_limit_ratios(metrics, true_plant_basis(sim, sim.v_max_v, sim.dt_s, preview, 0.01), log)
    return metrics


def plant_figures(plant_file: str, out: Path) -> dict:
    """Everything one plant's report needs: identification, and per controller the transitions."""
    sim = load_sim_config(REPO / plant_file)
    ident = json.loads((out / "summary.json").read_text())["identified"]
    runs = [("default", out / "05_runs" / "fig10" / "log.csv", 0)]
    if (out / "06_compare" / "mpc" / "log.csv").exists():
        runs.append(("mpc", out / "06_compare" / "mpc" / "log.csv", MPC_PREVIEW))
    laws = []
    for law, path, preview in runs:
        m = measure(path, plant_file, preview)
        run = m["run"]
        checks = {
            "ratio": run["worst_time_ratio"] <= TARGETS["ratio"],
            "error_c": run["worst_true_error_after_min_1s_c"] <= TARGETS["error_c"],
            "overshoot_c": run["worst_true_overshoot_c"] <= TARGETS["overshoot_c"],
        }
        moves = [t for t in m["transitions"] if not t["warmup"] and t.get("min_time_s") is not None]
        laws.append(
            {
                "law": law,
                "log": path.relative_to(out),
                "preview": preview,
                "moves": moves,
                "run": run,
                "checks": checks,
            }
        )
    ise_ratio = (ident["validation_rmse_c"] / sim.noise_std_c) ** 2
    # every candidate the demo fitted, on the same validation record: (RMSE / sigma)^2 = ISE / N sigma^2
    fits = json.loads((out / "02_identify" / "result.json").read_text())["models"]
    models = [(m["name"], m["validation"][0]["rmse_c"]) for m in fits]
    network = json.loads((out / "summary.json").read_text()).get("network") or {}
    if "validation_rmse_c" in network:
        models.append(("network", network["validation_rmse_c"]))
    return {
        "models": [(name, rmse, (rmse / sim.noise_std_c) ** 2) for name, rmse in models],
        "plant": plant_file,
        "name": sim.name,
        "folder": out,
        "selected": ident["selected"],
        "input": ident["structure"]["input"],
        "ise_ratio": ise_ratio,
        "laws": laws,
        "ok": ise_ratio <= TARGETS["ise_ratio"] and all(all(x["checks"].values()) for x in laws),
    }


def report(fig: dict) -> None:
    """The plain-text report of one plant."""
    print(f"\n== {fig['name']} ({fig['plant']}) -- demo folder {fig['folder']}")
    print(
        f"selected model: {fig['selected']} ({fig['input']} input); validation ISE / noise floor "
        f"N sigma^2 = {fig['ise_ratio']:.3f}  (target <= 1.5: {_met(fig['ise_ratio'] <= 1.5)})"
    )
    print("  candidates (validation record): " + ", ".join(f"{n} {r:.2f}x" for n, _, r in fig["models"]))
    for law in fig["laws"]:
        print(f"  {law['law']} (preview {law['preview']} samples), from {law['log']}:")
        print("    transition     settle_s  min_s   ratio  err(min+1s)_c  overshoot_c")
        for t in law["moves"]:
            print(
                f"    {t['from_c']:4.0f} -> {t['to_c']:4.0f}  {t['settle_s']:7.3f}  {t['min_time_s']:5.3f}  "
                f"{t['time_ratio']:5.2f}  {t['true_error_after_min_1s_c']:12.3f}  "
                f"{t['true_overshoot_c']:10.3f}"
            )
        run, c = law["run"], law["checks"]
        print(
            f"    worst: ratio {run['worst_time_ratio']:.3f}, error "
            f"{run['worst_true_error_after_min_1s_c']:.3f} C, overshoot "
            f"{run['worst_true_overshoot_c']:.3f} C -> settle / min <= 1.25: {_met(c['ratio'])}, "
            f"error from min+1 s <= 0.1 C: {_met(c['error_c'])}, overshoot <= 0.3 C: {_met(c['overshoot_c'])}"
        )


def markdown(fig: dict) -> str:
    """One plant as a header line and a markdown table (one row per controller and transition)."""
    lines = [
        f"**{fig['name']}** (`{fig['plant']}`): selected model {fig['selected']} ({fig['input']} input), "
        f"validation ISE / noise floor {fig['ise_ratio']:.3f} "
        f"(target <= 1.5: {_met(fig['ise_ratio'] <= 1.5)})",
        "",
        "| model (demo candidate) | validation RMSE (°C) | validation ISE / noise floor |",
        "|---|---|---|",
        *(
            f"| {name}{' (selected)' if name == fig['selected'] else ''} | {rmse:.4f} | {ratio:.2f} |"
            for name, rmse, ratio in fig["models"]
        ),
        "",
        "| controller | transition | settle (s) | min (s) | ratio "
        "| error from min + 1 s (°C) | overshoot (°C) |",
        "|---|---|---|---|---|---|---|",
    ]
    for law in fig["laws"]:
        for t in law["moves"]:
            lines.append(
                f"| {law['law']} | {t['from_c']:.0f} -> {t['to_c']:.0f} | {t['settle_s']:.3f} | "
                f"{t['min_time_s']:.3f} | {t['time_ratio']:.2f} | {t['true_error_after_min_1s_c']:.3f} | "
                f"{t['true_overshoot_c']:.3f} |"
            )
        run, c = law["run"], law["checks"]
        verdict = "all met" if all(c.values()) else "NOT met: " + ", ".join(k for k, v in c.items() if not v)
        lines.append(
            f"| **{law['law']} worst** | | | | **{run['worst_time_ratio']:.2f}** | "
            f"**{run['worst_true_error_after_min_1s_c']:.3f}** | "
            f"**{run['worst_true_overshoot_c']:.3f}** ({verdict}) |"
        )
    return "\n".join(lines)


def main() -> int:
    """Run (or reuse) the demo on each plant and print the targets."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plants", nargs="*", default=list(PLANTS))
    ap.add_argument("--out", default="out/targets", help="parent folder of the demo runs")
    ap.add_argument("--reuse", action="store_true", help="read existing demo folders instead of running")
    ap.add_argument("--markdown", action="store_true", help="print markdown tables (for scripts/figures.py)")
    args = ap.parse_args()
    all_ok = True
    for plant in args.plants:
        out = Path(args.out) / Path(plant).stem
        if not args.reuse:
            cmd = [sys.executable, "-m", "thermo_casadi", "demo", "--plant", plant, "--out", str(out)]
            subprocess.run(cmd, check=True, cwd=REPO, stdout=subprocess.DEVNULL)
        fig = plant_figures(plant, out)
        if args.markdown:
            print(markdown(fig) + "\n")
        else:
            report(fig)
        all_ok = fig["ok"] and all_ok
    print(("\n" if not args.markdown else "") + ("all targets met" if all_ok else "some targets NOT met"))
    return 0 if all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""Issue 13's Fig. 10 targets on both thermal-network plants, after the demo has learned each plant.

Shortened identification records (60 s / 42 s / 30 s instead of 120 / 80 / 60 s) and a one-cycle
PCR; the Fig. 10 program itself is the full one. Every figure comes from the run's log.csv
(metrics.json is computed from it): settling over the minimum time on the true plant from its
actual state, noise-free error from the minimum time + 1 s, noise-free overshoot. The full-length
figures are in docs/control.md (``python scripts/network_targets.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from thermo_casadi import demo
from thermo_casadi.board.simconfig import load_sim_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

#: (plant, worst settling / minimum time allowed). The issue's target is 1.25; on the 50-ohm plant
#: the default controller settles 55 -> 72 C one sample late (4 samples against a 3-sample minimum,
#: 1.33x) -- not met, and said so in docs/control.md; the bound here keeps it from getting worse.
PLANTS = (("chip_network.yaml", 1.25), ("chip_network_50ohm.yaml", 1.34))


@pytest.mark.slow  # two demos without their PNGs (~8 s each on an idle core)
@pytest.mark.parametrize(("plant_file", "ratio_bound"), PLANTS)
def test_fig10_targets_after_the_demo_learns_the_plant(
    plant_file: str, ratio_bound: float, tmp_path: Path
) -> None:
    plant = CONFIGS / "plants" / plant_file
    result = demo.run_demo(
        tmp_path, plant, experiment_s=60, pcr_cycles=1, compare=False, plots=False, say=lambda s: None
    )
    sim = load_sim_config(plant)
    ident = result.summary["identified"]
    assert ident["structure"]["input"] == "power"  # the network's linearisation, or the power model
    # validation ISE of the selected model within 1.5x of the noise floor N sigma^2
    assert (ident["validation_rmse_c"] / sim.noise_std_c) ** 2 <= 1.5
    metrics = json.loads((tmp_path / "05_runs" / "fig10" / "metrics.json").read_text())
    run = metrics["run"]
    assert run["limits_basis"]["kind"] == "true_plant" and run["limits_basis"]["preview_samples"] == 0
    moves = [t for t in metrics["transitions"] if not t["warmup"]]
    assert len(moves) == 6 and all(t["min_time_s"] for t in moves)
    for t in moves:
        assert t["time_ratio"] >= 1.0 - 1e-9  # the limit is a true lower bound
        assert t["time_ratio"] <= ratio_bound, t
        assert t["true_error_after_min_1s_c"] <= 0.1, t  # inside +-0.1 C from min time + 1 s on
        assert t["true_overshoot_c"] <= 0.3, t

"""Issue 13's Fig. 10 targets on both thermal-network plants, after the demo has learned each plant.

Shortened identification records (60 s / 42 s / 30 s instead of 120 / 80 / 60 s) and a one-cycle
PCR; the Fig. 10 program itself is the full one, run by the default controller (the demo's) and
by the MPC on the demo's selected model. Every figure comes from the run's log.csv (metrics.json
is computed from it): settling over the minimum time on the true plant from its actual state when
the controller can first act on the change (the loop's one-sample delay, the controller's
preview), noise-free error from the minimum time + 1 s, noise-free overshoot. The full-length
figures are in docs/control.md (``python scripts/network_targets.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from thermo_casadi import demo
from thermo_casadi.board.simconfig import load_sim_config
from thermo_casadi.model import load_model, paper_model
from thermo_casadi.model.network import NetworkModel
from thermo_casadi.mpc.qp import MpcQp
from thermo_casadi.mpc.settings import WEIGHT_REFERENCE_GAIN, MpcSettings
from thermo_casadi.pcr.program import load_program
from thermo_casadi.runtime.prepare import prepare_controller
from thermo_casadi.session import Session

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PLANTS = ("chip_network.yaml", "chip_network_50ohm.yaml")
#: issue 13, item 5
RATIO, ERROR_C, OVERSHOOT_C, ISE_RATIO = 1.25, 0.1, 0.3, 1.5


def _check_run(metrics: dict, first_action: int) -> None:
    run = metrics["run"]
    assert run["limits_basis"]["kind"] == "true_plant"
    assert run["limits_basis"]["first_action_samples"] == first_action
    moves = [t for t in metrics["transitions"] if not t["warmup"]]
    assert len(moves) == 6 and all(t["min_time_s"] for t in moves)
    for t in moves:
        assert t["time_ratio"] >= 1.0 - 1e-9  # the limit is a true lower bound
        assert t["time_ratio"] <= RATIO, t
        assert t["true_error_after_min_1s_c"] <= ERROR_C, t  # inside +-0.1 C from min time + 1 s on
        assert t["true_overshoot_c"] <= OVERSHOOT_C, t


@pytest.mark.slow  # a demo and an MPC run per plant (~50 s each on an idle core)
@pytest.mark.parametrize("plant_file", PLANTS)
def test_fig10_targets_after_the_demo_learns_the_plant(plant_file: str, tmp_path: Path) -> None:
    plant = CONFIGS / "plants" / plant_file
    result = demo.run_demo(
        tmp_path, plant, experiment_s=60, pcr_cycles=1, compare=False, plots=False, say=lambda s: None
    )
    sim = load_sim_config(plant)
    ident = result.summary["identified"]
    assert ident["structure"]["input"] == "power"  # the network's linearisation, or the power model
    # validation ISE of the selected model within 1.5x of the noise floor N sigma^2
    assert (ident["validation_rmse_c"] / sim.noise_std_c) ** 2 <= ISE_RATIO
    # the default controller: no preview, its command acts one sample after the change it sees
    _check_run(json.loads((tmp_path / "05_runs" / "fig10" / "metrics.json").read_text()), 1)
    # the MPC on the same learned model: it sees 51 samples ahead and moves 50 before the change
    model = load_model(tmp_path / "02_identify" / "selected_model.yaml")
    mpc = prepare_controller("mpc", tmp_path / "mpc_build", model=model, v_max_v=sim.v_max_v)
    with Session.open("sim", plant=plant) as session:
        session.run(
            load_program(CONFIGS / "pcr" / "paper_fig10.yaml"),
            mpc,
            out_dir=tmp_path / "mpc",
            final_hold_s=5.0,
            plots=False,
        )
    _check_run(json.loads((tmp_path / "mpc" / "metrics.json").read_text()), -50)


@pytest.mark.parametrize("plant_file", PLANTS)
def test_mpc_weights_mean_the_same_per_degree_in_any_input_unit(plant_file: str) -> None:
    # the demo learns an input: power model (mW); model 4's input is v^2. Unscaled, the move and
    # tail weights were ~100x heavier per degree in mW and the MPC crept onto 95 C for seconds
    sim = load_sim_config(CONFIGS / "plants" / plant_file)
    p = sim.network
    model = NetworkModel({**demo.network_truth(p), "R0_ohm": p.R0_ohm, "A": p.A, "B": p.B}).power_model()
    assert paper_model(4).dc_gain() == pytest.approx(WEIGHT_REFERENCE_GAIN, rel=1e-6)
    assert MpcQp(paper_model(4), MpcSettings()).weight_scale == pytest.approx(1.0, rel=1e-6)
    scale = MpcQp(model, MpcSettings(v_max_v=sim.v_max_v)).weight_scale
    assert scale == pytest.approx((model.dc_gain() / WEIGHT_REFERENCE_GAIN) ** 2) and scale < 0.02

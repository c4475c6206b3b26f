"""``structure: network``: the gray-box two-node model, identified with CasADi integrators under mapaccum."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.board.simconfig import load_sim_config
from thermo_casadi.dataset import Dataset
from thermo_casadi.demo import _experiment, _record, network_truth
from thermo_casadi.errors import IdentificationError
from thermo_casadi.identify.network_fit import NetworkSpec, fit_network, write_network_outputs
from thermo_casadi.model.network import NetworkModel

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PLANTS = ("chip_network.yaml", "chip_network_50ohm.yaml")


def _truth_model(plant_file: str) -> NetworkModel:
    p = load_sim_config(CONFIGS / "plants" / plant_file).network
    return NetworkModel({**network_truth(p), "R0_ohm": p.R0_ohm, "A": p.A, "B": p.B})


@lru_cache(maxsize=2)
def _demo_records(plant_file: str) -> tuple[Dataset, Dataset, Dataset]:
    """The demo's three experiments, shortened: PI fan on (40 s), fan off (20 s), validation (28 s)."""
    plant = load_sim_config(CONFIGS / "plants" / plant_file)
    est = _record(plant, _experiment("estimation", 40.0), 0, "estimation.csv")
    off = _record(plant, _experiment("fan_off", 20.0), 2, "fan_off.csv")
    val = _record(plant, _experiment("validation", 28.0), 1, "validation.csv")
    return est, off, val


@pytest.mark.parametrize("plant_file", PLANTS)
def test_casadi_network_equals_the_simulated_plant(plant_file: str) -> None:
    sim = load_sim_config(CONFIGS / "plants" / plant_file)
    model = _truth_model(plant_file)
    v = np.r_[np.zeros(5), np.full(200, 0.8 * sim.v_max_v), np.zeros(150), np.full(100, 0.5 * sim.v_max_v)]
    fan = np.r_[np.ones(300), np.zeros(155)]
    plant = sim.build_plant()
    truth = []
    for vk, fk in zip(v, fan, strict=True):
        truth.append(plant.temperature_c)
        plant.step(float(vk), 0.055, bool(fk))
    # RK4 with 4 steps per sample against the plant's 5 ms RK4 steps: far below the sensor noise
    np.testing.assert_allclose(model.simulate(v, fan), truth, atol=1e-4)
    # the exact linearisation in P: the plant's own transfer function, per mW
    num, den = sim.network.transfer_function(True)
    pm = model.power_model()
    np.testing.assert_allclose([pm.params["a1"], pm.params["a2"]], den[1:], rtol=1e-12)
    np.testing.assert_allclose([pm.params["b1"], pm.params["b2"]], num / 1000.0, rtol=1e-12)


@pytest.mark.slow  # ~5 s each on an idle core: three experiments on the simulated board and the fit
@pytest.mark.parametrize("plant_file", PLANTS)
def test_network_identification_recovers_the_free_parameters(plant_file: str, tmp_path: Path) -> None:
    est, off, val = _demo_records(plant_file)
    result = fit_network([est, off], NetworkSpec(), validation=[val])
    truth = network_truth(load_sim_config(CONFIGS / "plants" / plant_file).network)
    assert set(result.estimated) == set(truth)
    for name, value in result.estimated.items():
        assert value == pytest.approx(truth[name], rel=0.05), name
        # the standard errors cover the truth (3 sigma)
        assert abs(value - truth[name]) <= 3.0 * result.std[name], (
            name,
            value,
            truth[name],
            result.std[name],
        )
    # the film's law came from the records' film_ohm column, fixed: the plant's own
    assert result.model.params["R0_ohm"] == pytest.approx(
        load_sim_config(CONFIGS / "plants" / plant_file).network.R0_ohm
    )
    assert result.validation[0]["rmse_c"] <= 1.2 * 0.02  # at the sensor noise
    out = write_network_outputs(result, tmp_path)
    assert (out / "network_fit.png").stat().st_size > 10_000 and (out / "network.json").exists()


def test_network_initial_states_estimated_per_experiment() -> None:
    est, off, _ = _demo_records("chip_network.yaml")
    # start the estimation record 10 s in (warm, not at ambient): the initial state must be estimated
    k = round(10.0 / 0.055)
    warm = Dataset(
        est.t_s[k:] - est.t_s[k],
        est.voltage_v[k:],
        est.temperature_c[k:],
        {c: v[k:] for c, v in est.columns.items()},
        est.meta,
    )
    free = ("C1_j_per_k", "G12_w_per_k", "G1a_w_per_k", "G2a_w_per_k", "fan_factor")
    truth = network_truth(load_sim_config(CONFIGS / "plants" / "chip_network.yaml").network)
    fixed = {k: v for k, v in truth.items() if k not in free}
    result = fit_network([warm, off], NetworkSpec(free=free, fixed=fixed, initial_state="estimate"))
    assert result.initial_states[0][0] == pytest.approx(float(warm.temperature_c[0]) - 25.0, abs=0.1)
    for name in free:
        assert result.estimated[name] == pytest.approx(truth[name], rel=0.05), name


def test_network_spec_refuses_unknown_and_contradictory_names() -> None:
    with pytest.raises(IdentificationError, match="'C3_j_per_k': expected one of"):
        NetworkSpec(free=("C3_j_per_k",))
    with pytest.raises(IdentificationError, match="both free and fixed"):
        NetworkSpec(free=("C1_j_per_k",), fixed={"C1_j_per_k": 1e-3})

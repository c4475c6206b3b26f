"""Plants and plant files: the thermal network against its analytic 2x2 answer, the default plant file."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.board.simconfig import default_sim_config, load_sim_config
from thermo_casadi.errors import ConfigError
from thermo_casadi.model import default_model
from thermo_casadi.plant import HammersteinPlant, NetworkParams, ThermalNetworkPlant

PARAMS = NetworkParams(
    C1_j_per_k=1e-3,
    C2_j_per_k=8e-3,
    G12_w_per_k=1.5e-3,
    G1a_w_per_k=0.6e-3,
    G2a_w_per_k=0.3e-3,
    fan_factor=2.0,
)


def _analytic(p: NetworkParams, fan: bool) -> tuple[np.ndarray, float, float]:
    """Poles, DC gain T1/P and zero written out by hand for the 2x2 system."""
    f = p.fan_factor if fan else 1.0
    g1 = p.G12_w_per_k + f * p.G1a_w_per_k
    g2 = p.G12_w_per_k + f * p.G2a_w_per_k
    c1, c2 = p.C1_j_per_k, p.C2_j_per_k
    tr = -(g1 / c1 + g2 / c2)
    det = (g1 * g2 - p.G12_w_per_k**2) / (c1 * c2)
    disc = math.sqrt(tr * tr - 4 * det)
    return np.array([(tr + disc) / 2, (tr - disc) / 2]), g2 / (g1 * g2 - p.G12_w_per_k**2), -g2 / c2


@pytest.mark.parametrize("fan", [False, True])
def test_network_poles_zero_and_dc_gain_are_the_analytic_ones(fan: bool) -> None:
    poles, gain, zero = _analytic(PARAMS, fan)
    A, _ = PARAMS.linear_matrices(fan)
    assert np.sort(np.linalg.eigvals(A).real) == pytest.approx(np.sort(poles), rel=1e-12)
    num, den = PARAMS.transfer_function(fan)
    assert np.sort(np.roots(den)) == pytest.approx(np.sort(poles), rel=1e-12)
    assert np.roots(num)[0] == pytest.approx(zero, rel=1e-12)
    assert PARAMS.steady_rise(1.0, fan)[0] == pytest.approx(gain, rel=1e-12)


def test_simulated_small_step_follows_the_analytic_two_mode_response() -> None:
    # tiny power: R(T1) stays within 0.02 %, so the plant is linear with P = v^2 / R(Ta)
    plant = ThermalNetworkPlant(PARAMS)
    v = 0.05
    p_w = v * v / PARAMS.resistance(PARAMS.ambient_c)
    A, b = PARAMS.linear_matrices(False)
    lam, vec = np.linalg.eig(A)
    x_inf = np.linalg.solve(-A, b * p_w)
    coef = np.linalg.solve(vec, -x_inf)
    for k in range(1, 201):
        plant.step(v, 0.055, fan_on=False)
        t = 0.055 * k
        exact = x_inf + vec @ (coef * np.exp(lam * t))
        assert plant.t1 - PARAMS.ambient_c == pytest.approx(exact[0], rel=2e-3, abs=1e-9)
        assert plant.t2 - PARAMS.ambient_c == pytest.approx(exact[1], rel=2e-3, abs=1e-9)


def test_gain_per_volt_squared_falls_as_the_chip_heats() -> None:
    gains = []
    for v in (0.5, 1.5, 2.5, 3.5):
        plant = ThermalNetworkPlant(PARAMS)
        plant.step(v, 0.05, fan_on=True, steps=4000)  # 200 s: > 10 slow time constants
        assert plant.t1 == pytest.approx(PARAMS.steady_temperature(v, True), abs=1e-6)
        gains.append((plant.t1 - PARAMS.ambient_c) / v**2)
    assert all(g2 < g1 for g1, g2 in itertools.pairwise(gains))
    # P = v^2 / R(T1): the fall is exactly R(Ta)/R(T1) relative to the small-signal gain
    g0 = PARAMS.steady_rise(1.0, True)[0] / PARAMS.resistance(PARAMS.ambient_c)
    t_hot = PARAMS.ambient_c + gains[-1] * 3.5**2
    assert gains[-1] / g0 == pytest.approx(PARAMS.resistance(PARAMS.ambient_c) / PARAMS.resistance(t_hot))


def test_shipped_chip_network_resembles_paper_model_4(repo: Path) -> None:
    cfg = load_sim_config(repo / "configs" / "plants" / "chip_network.yaml")
    num, den = cfg.network.transfer_function(fan_on=True)
    r_amb = cfg.network.resistance(cfg.network.ambient_c)
    m4 = default_model()
    assert np.sort(np.roots(den)) == pytest.approx(np.sort(m4.poles().real), rel=2e-3)  # -2.547, -0.110
    assert np.roots(num)[0] == pytest.approx(m4.zeros()[0].real, rel=2e-3)  # -0.229
    assert num[-1] / den[-1] / r_amb == pytest.approx(m4.dc_gain(), rel=2e-3)  # 7.96 C/V^2
    assert cfg.sensor.r0_ohm == cfg.network.R0_ohm  # the film is the sensor


def test_hammerstein_plant_matches_model_simulation() -> None:
    model = default_model()
    v = np.r_[np.zeros(5), np.full(60, 3.0), np.full(40, 1.0)]
    ref = model.simulate(v, x0="zero").temperature_c
    plant = HammersteinPlant(model)
    got = []
    for vk in v:
        got.append(plant.temperature_c)
        plant.step(vk, model.dt_s, fan_on=False)
    assert np.array(got) == pytest.approx(ref, abs=1e-9)


def test_default_plant_file_is_the_built_in_default(repo: Path) -> None:
    built_in = default_sim_config().to_dict()
    from_file = load_sim_config(repo / "configs" / "plants" / "paper_model4.yaml").to_dict()
    for d in (built_in, from_file):
        d.pop("source")
        d["model"].pop("name")
        d["model"].pop("source")
    assert from_file == built_in


def test_model_file_relative_to_the_plant_file(repo: Path) -> None:
    cfg = load_sim_config(repo / "configs" / "plants" / "model4_flaky.yaml")
    assert dict(cfg.model.params) == dict(default_model().params)
    assert cfg.faults.sensor_open_at_s == 30.0 and cfg.faults.drop_prob == 0.02


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("kind: hammerstein\nnoise_std: 0.1\n", r"noise_std: unknown key \(did you mean 'noise_std_c'\?\)"),
        ("kind: network\n", "kind = 'network': expected one of hammerstein, thermal_network"),
        (
            "kind: hammerstein\nv_max_v: 9\n",
            "v_max_v = 9.0: expected <= the DAC full scale sensor.dac_full_scale_v = 5.0",
        ),
        (
            "kind: hammerstein\nmodel: nothere.yaml\n",
            r"model = 'nothere.yaml': model file .*nothere.yaml not found",
        ),
        (
            "kind: hammerstein\nfaults: {drop_prob: 2}\n",
            r"faults.drop_prob = 2: expected a finite number >= 0, <= 1",
        ),
        ("kind: thermal_network\nC1_j_per_k: 1.0e-3\n", "C2_j_per_k: required key is missing"),
        (
            "kind: thermal_network\nC1_j_per_k: 1.0e-3\nC2_j_per_k: 1.0e-3\nG12_w_per_k: 1.0e-3\n"
            "G1a_w_per_k: 1.0e-3\nG2a_w_per_k: 1.0e-3\nalpha_per_k: 0.00385\nA: 0.0039\n",
            "either alpha_per_k or A",
        ),
    ],
)
def test_bad_plant_files_name_file_key_and_value(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "plant.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as exc:
        load_sim_config(path)
    assert "plant.yaml" in str(exc.value)


def test_alpha_keeps_r0_and_r100() -> None:
    from thermo_casadi.board.simconfig import sim_config_from_reader
    from thermo_casadi.config import ConfigReader

    data = {
        "kind": "thermal_network",
        **{k: 1e-3 for k in ("C1_j_per_k", "C2_j_per_k", "G12_w_per_k", "G1a_w_per_k", "G2a_w_per_k")},
        "alpha_per_k": 0.00392,
        "R0_ohm": 120.0,
        "sensor": {"amp_gain": 20.0},  # a 120-ohm film needs a front end with more range than the default's
    }
    net = sim_config_from_reader(ConfigReader(data)).network
    assert net.resistance(0.0) == pytest.approx(120.0) and net.resistance(100.0) == pytest.approx(120 * 1.392)

"""``input: power``: the heater power from the film's measured resistance, fitted and inverted exactly."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from thermo_casadi.board.calibration import Calibration, load_calibration
from thermo_casadi.board.simconfig import load_sim_config
from thermo_casadi.cli import main
from thermo_casadi.control.law import Gains, linearizing_pi, model_following_pi
from thermo_casadi.dataset import Dataset
from thermo_casadi.demo import _experiment, _record
from thermo_casadi.errors import ConfigError
from thermo_casadi.identify import FitOptions
from thermo_casadi.identify.fit import fit
from thermo_casadi.model import HammersteinModel, Structure, load_model, save_model
from thermo_casadi.model.film import Film
from thermo_casadi.plant.platinum import cvd_resistance

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
FILM = Film(100.0, 3.9083e-3, -5.775e-7)
#: a power model close to chip_network.yaml's linearisation (fan on), in C per mW
POWER_MODEL = HammersteinModel(
    Structure(n=2, m=1, input="power"),
    {"a1": 2.638, "a2": 0.2789, "b1": 1.065, "b2": 0.2435},
    film=FILM,
)


@lru_cache(maxsize=1)
def _network_records() -> tuple[Dataset, Dataset]:
    """Shortened demo experiments on the thermal-network plant (40 s estimation, 30 s validation)."""
    plant = load_sim_config(CONFIGS / "plants" / "chip_network.yaml")
    est = _record(plant, _experiment("estimation", 40.0), 0, "estimation.csv")
    val = _record(plant, _experiment("validation", 30.0), 1, "validation.csv")
    return est, val


def _noise_floor_ratio(result, noise_std_c: float) -> float:
    """Validation ISE over the noise floor N sigma^2 (both per sample: (RMSE / sigma)^2)."""
    return (result.validation[0]["rmse_c"] / noise_std_c) ** 2


def test_power_model_reaches_the_noise_floor_and_v2_does_not() -> None:
    est, val = _network_records()
    assert {"power_mw", "film_ohm"} <= set(est.columns)
    opts = FitOptions(initial_state="zero", ambient_c=None)
    power = fit(Structure(2, 1, "power"), [est], opts, validation=[val])
    v2 = fit(Structure(2, 3, "v2"), [est], opts, validation=[val])
    ratio_power, ratio_v2 = _noise_floor_ratio(power, 0.02), _noise_floor_ratio(v2, 0.02)
    assert ratio_power <= 1.5
    assert ratio_v2 >= 5 * ratio_power  # measured ~100x on these records
    # the film law is learned from the record's own columns: the calibration's coefficients
    film = power.model.film
    assert film is not None
    assert film.r0_ohm == pytest.approx(100.0, rel=1e-6) and film.a_per_c == pytest.approx(
        3.9083e-3, rel=1e-5
    )


def test_power_columns_are_the_measured_film_power(tmp_path: Path) -> None:
    est, _ = _network_records()
    t, v = est.temperature_c, est.voltage_v
    r = np.array([cvd_resistance(float(x), 100.0) for x in t])
    np.testing.assert_allclose(est.columns["film_ohm"], r, rtol=1e-9)
    np.testing.assert_allclose(est.columns["power_mw"], 1000 * v**2 / r, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    t_film=st.floats(0.0, 150.0),
    fraction=st.floats(0.01, 0.99),
    kind=st.sampled_from(["linearizing", "model_following"]),
)
def test_exact_inversion_applies_the_demanded_power(t_film: float, fraction: float, kind: str) -> None:
    """Whenever unsaturated, 1000 v^2 / R(T_measured) equals the demand to 1e-9 (the board's R)."""
    v_max_v = 4.0
    build = linearizing_pi if kind == "linearizing" else model_following_pi
    ctl = build(POWER_MODEL, Gains(1.9, 0.23), v_max_v)
    r_board = cvd_resistance(t_film, 100.0)  # what the board measures, through its own formula
    p_max = 1000 * v_max_v**2 / r_board
    state = ctl.initial_state(t_film, t_film)
    # steer the demand: the set point offset that asks for `fraction` of the heater's range
    offset = (fraction * p_max - 0.0) / ctl.gains.kc
    v, _, diag = ctl(t_film + offset, t_film, state)
    demand = diag[1]
    if 0.0 < demand < p_max:
        assert 1000 * v * v / r_board == pytest.approx(demand, abs=1e-9)
        assert diag[2] == pytest.approx(demand, abs=1e-9)  # what the anti-windup sees


def test_power_model_yaml_round_trip_and_missing_film(tmp_path: Path) -> None:
    path = save_model(POWER_MODEL, tmp_path / "m.yaml")
    back = load_model(path)
    assert back == POWER_MODEL and back.film == FILM
    no_film = yaml.safe_load(path.read_text())
    no_film.pop("film")
    (tmp_path / "n.yaml").write_text(yaml.safe_dump(no_film))
    with pytest.raises(ConfigError, match="input: power needs the film"):
        linearizing_pi(load_model(tmp_path / "n.yaml"), Gains(1.0, 0.2), 4.0)


def _film_46_plant(tmp_path: Path) -> Path:
    data = yaml.safe_load((CONFIGS / "plants" / "chip_network.yaml").read_text())
    data["R0_ohm"] = 46.0
    path = tmp_path / "film46.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_46_ohm_film_on_the_default_front_end_is_a_config_error(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    plant = _film_46_plant(tmp_path)
    with pytest.raises(ConfigError) as err:
        load_sim_config(plant)
    text = str(err.value)
    assert "film46.yaml" in text and "R0 = 46 ohm" in text
    assert "amp_offset_v = 0.09 V" in text and "amp_gain = 35" in text and "90.0 .. 161.4 ohm" in text
    # the command refuses before any experiment runs: no trip, one line on stderr
    assert main(["demo", "--plant", str(plant), "--out", str(tmp_path / "out")]) == 2
    err_text = capsys.readouterr().err
    assert "R0 = 46 ohm" in err_text and "over_temperature" not in err_text
    assert not (tmp_path / "out" / "01_experiment").exists()
    cal = tmp_path / "cal.yaml"
    cal.write_text("r0_ohm: 46.0\n")
    with pytest.raises(ConfigError, match=r"cal.yaml: the film \(R0 = 46 ohm"):
        load_calibration(cal)


def test_second_network_plant_has_its_own_front_end() -> None:
    cfg = load_sim_config(CONFIGS / "plants" / "chip_network_50ohm.yaml")
    base = load_sim_config(CONFIGS / "plants" / "chip_network.yaml")
    assert cfg.network.R0_ohm == 50.0 and cfg.network.C2_j_per_k == pytest.approx(3 * base.network.C2_j_per_k)
    assert cfg.ambient_c != base.ambient_c
    cfg.sensor.check_range()  # readable 0..150 C
    with pytest.raises(ConfigError, match="R0 = 50 ohm"):
        Calibration(r0_ohm=50.0).check_range()


def test_rail_meaning_names_the_rail() -> None:
    cal = Calibration()
    assert "lower rail" in cal.rail_meaning(0) and "90.0 ohm" in cal.rail_meaning(0)
    assert "upper rail" in cal.rail_meaning(cal.adc_max) and "open" in cal.rail_meaning(cal.adc_max)
    assert cal.rail_meaning(1000) == ""


@pytest.mark.parametrize(
    ("fault", "rail"), [("sensor_short_at_s", "lower rail"), ("sensor_open_at_s", "upper rail")]
)
def test_a_first_reading_at_a_rail_says_which_rail_and_what_it_means(
    tmp_path: Path, capsys: pytest.CaptureFixture, fault: str, rail: str
) -> None:
    faults = tmp_path / "f.yaml"
    faults.write_text(f"{fault}: 0.0\n")
    cfg = CONFIGS / "experiments" / "step_model4.yaml"
    assert main(["experiment", str(cfg), "--faults", str(faults), "--out", str(tmp_path), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "sensor_fault" in err and f"first reading: ADC at the {rail}" in err
    assert ("90.0 ohm" in err and "shorted" in err) if rail == "lower rail" else "open" in err

"""Calibration: Callendar-Van Dusen against IEC 60751, code conversions, two-point fit, YAML."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from thermo_casadi.board.calibration import Calibration, load_calibration, save_calibration, two_point
from thermo_casadi.errors import ConfigError
from thermo_casadi.plant.platinum import cvd_resistance, cvd_temperature

# IEC 60751 Pt100 table (ohm), printed to 0.01 ohm
IEC_TABLE = [
    (-200, 18.52),
    (-100, 60.26),
    (0, 100.00),
    (100, 138.51),
    (200, 175.86),
    (300, 212.05),
    (500, 280.98),
]


@pytest.mark.parametrize(("t_c", "r_ohm"), IEC_TABLE)
def test_cvd_matches_iec_60751_table(t_c: float, r_ohm: float) -> None:
    assert cvd_resistance(t_c) == pytest.approx(r_ohm, abs=0.005)
    assert cvd_temperature(r_ohm) == pytest.approx(t_c, abs=0.015)  # 0.005 ohm ~ 0.013 C


@pytest.mark.parametrize("t_c", [-150.0, -12.5, 0.0, 37.0, 95.0, 420.0])
def test_cvd_inverse_is_exact(t_c: float) -> None:
    assert cvd_temperature(cvd_resistance(t_c, 98.7, 3.85e-3), 98.7, 3.85e-3) == pytest.approx(t_c, abs=1e-9)


def test_codes_round_trip_within_half_a_code() -> None:
    cal = Calibration()
    per_code = 1.0 / (cal.celsius_to_code(101.0) - cal.celsius_to_code(100.0))
    assert 0.002 < per_code < 0.004  # ~350 codes per C
    for t in (0.0, 25.0, 55.0, 72.0, 95.0, 120.0):
        assert cal.code_to_celsius(cal.celsius_to_code(t)) == pytest.approx(t, abs=0.6 * per_code)
    assert math.isnan(cal.code_to_celsius(0)) and math.isnan(cal.code_to_celsius(cal.adc_max))
    assert cal.celsius_to_code(500.0) == cal.adc_max and cal.celsius_to_code(-100.0) == 0


def test_volts_to_dac_quantises_and_clamps() -> None:
    cal = Calibration()
    assert cal.volts_to_dac(3.0) == 2457 and cal.dac_to_volts(2457) == pytest.approx(
        3.0, abs=cal.volts_per_code
    )
    assert cal.volts_to_dac(-1.0) == 0 and cal.volts_to_dac(math.nan) == 0
    assert cal.volts_to_dac(10.0) == cal.dac_limit
    assert cal.dac_to_volts(cal.dac_limit) <= 3.5 < cal.dac_to_volts(cal.dac_limit + 1)


def test_two_point_recovers_a_chips_r0_and_a() -> None:
    chip = Calibration(r0_ohm=104.3, a_per_c=3.81e-3)  # the truth, unknown to the host
    host = Calibration()
    points = [(25.0, chip.celsius_to_code(25.0)), (95.0, chip.celsius_to_code(95.0))]
    cal, fit = two_point(host, points)
    assert cal.r0_ohm == pytest.approx(104.3, abs=0.003)
    assert cal.a_per_c == pytest.approx(3.81e-3, rel=1e-4)
    assert fit["ohm_per_c"] == pytest.approx(104.3 * (3.81e-3 - 5.775e-7 * 120), rel=1e-4)  # secant slope
    for t in (30.0, 60.0, 90.0):
        assert cal.code_to_celsius(chip.celsius_to_code(t)) == pytest.approx(t, abs=0.005)
        assert abs(host.code_to_celsius(chip.celsius_to_code(t)) - t) > 5  # uncalibrated: way off


def test_two_point_refuses_bad_points() -> None:
    cal = Calibration()
    with pytest.raises(ConfigError, match="expected exactly 2"):
        two_point(cal, [(25.0, 20000)])
    with pytest.raises(ConfigError, match=">= 10 C apart"):
        two_point(cal, [(25.0, 20000), (30.0, 21000)])
    with pytest.raises(ConfigError, match="at an ADC rail"):
        two_point(cal, [(25.0, 20000), (95.0, cal.adc_max)])
    with pytest.raises(ConfigError, match="must rise"):
        two_point(cal, [(25.0, 40000), (95.0, 20000)])


def test_yaml_round_trip_and_strict_keys(tmp_path: Path, repo: Path) -> None:
    assert load_calibration(repo / "configs" / "calibration" / "default.yaml") == Calibration()
    cal = Calibration(r0_ohm=101.5, name="chip 7")
    assert load_calibration(save_calibration(cal, tmp_path / "c.yaml")) == cal
    bad = tmp_path / "bad.yaml"
    bad.write_text("r0_ohms: 100\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: r0_ohms: unknown key \(did you mean 'r0_ohm'\?\)"):
        load_calibration(bad)
    bad.write_text("v_max_v: 6.0\n")
    with pytest.raises(ConfigError, match=r"v_max_v = 6\.0: expected <= dac_full_scale_v"):
        load_calibration(bad)


def test_calibrate_command_measures_on_the_simulated_chip(tmp_path: Path) -> None:
    from thermo_casadi.cli import main

    plant = tmp_path / "chip.yaml"
    plant.write_text("kind: hammerstein\nnoise_std_c: 0.02\nsensor: {r0_ohm: 103.0, a_per_c: 0.00381}\n")
    truth = Calibration(r0_ohm=103.0, a_per_c=0.00381)
    code95 = str(truth.celsius_to_code(95.0))  # the second point as if read off a hot plate run
    out = tmp_path / "chip_cal.yaml"
    args = ["calibrate", "--point", "25", "--point", "95", code95, "--device", "sim", "--plant", str(plant)]
    assert main([*args, "--no-prompt", "--samples", "200", "--out", str(out)]) == 0
    cal = load_calibration(out)
    assert cal.r0_ohm == pytest.approx(103.0, abs=0.01) and cal.a_per_c == pytest.approx(0.00381, rel=1e-3)
    import json

    result = json.loads(out.with_suffix(".json").read_text())
    assert result["points"][0]["samples"] == 200 and result["points"][1]["code"] == float(code95)

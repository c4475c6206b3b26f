"""Real-record identification: dead time, uneven sampling, foreign columns, identifiability, flags."""

from __future__ import annotations

import numpy as np
import pytest
from identify_helpers import random_steps

from thermo_casadi.dataset import Dataset
from thermo_casadi.errors import ConfigError, IdentificationError
from thermo_casadi.identify import fit
from thermo_casadi.identify.records import read_record, resample, split_at_gaps, starts_at_rest
from thermo_casadi.identify.synthetic import irregular_record
from thermo_casadi.model import HammersteinModel, Structure, load_model, save_model

#: A lamp-heated plate: two real poles (~4 s and ~25 s), 1 s sampling, heater in %.
PLATE = HammersteinModel(
    Structure(n=2, m=1, input="v", zero=False),
    {"a1": 0.25, "a2": 0.01, "b2": 0.004},
    ambient_c=22.0,
    dt_s=1.0,
)
#: Model 4 of the paper (n=2, m=2, u=v^2).
M4 = HammersteinModel(
    Structure(n=2, m=2, input="v2"),
    {"a1": 2.657, "a2": 0.281, "b1": 9.781, "b2": 2.236, "p1": 0.0129},
    ambient_c=25.0,
    dt_s=0.055,
)


def test_delay_round_trips_through_yaml_and_shifts_the_simulation(tmp_path) -> None:
    delayed = PLATE.replace(structure=PLATE.structure.with_delay(3))
    back = load_model(save_model(delayed, tmp_path / "m.yaml"))
    assert back.structure.delay == 3 and "delay=3" in back.structure.label()
    v = random_steps(200, seed=1, low=0.0, high=80.0)
    y0 = PLATE.simulate(v).temperature_c
    y3 = back.simulate(v).temperature_c
    np.testing.assert_allclose(y3[3:], PLATE.simulate(np.r_[np.full(3, v[0]), v[:-3]]).temperature_c[3:])
    assert not np.allclose(y0, y3)
    assert "delay" not in PLATE.to_dict()["structure"]  # delay 0: the file stays as it was


def test_negative_delay_is_refused_with_the_key() -> None:
    with pytest.raises(ConfigError, match=r"structure\.delay = -1"):
        Structure(n=1, delay=-1)


def test_fit_with_the_right_delay_recovers_the_plant() -> None:
    truth = PLATE.replace(structure=PLATE.structure.with_delay(3))
    v = random_steps(800, seed=2, low=0.0, high=80.0, hold=(10, 60))
    d = irregular_record(truth, v, np.ones(v.size), noise_std_c=0.02, seed=1)
    right = fit(truth.structure, d)
    wrong = fit(PLATE.structure, d)
    assert right.status == "converged"
    for k, value in truth.params.items():
        assert right.params[k] == pytest.approx(value, rel=0.02)
    assert right.metrics["fit_percent"] > wrong.metrics["fit_percent"] + 1.0


def test_two_level_input_warns_p1_not_identifiable_and_prbs_does_not() -> None:
    rng = np.random.default_rng(2)
    holds = rng.integers(40, 200, 40)
    for levels, expect in (([0.0, 3.0], True), ([0.5, 1.5, 2.5, 3.5], False)):
        v = np.concatenate([np.full(h, rng.choice(levels)) for h in holds])[:3000]
        y = M4.simulate(v).temperature_c + 0.05 * rng.standard_normal(v.size)
        r = fit(M4.structure, Dataset(np.arange(v.size) * 0.055, v, y))
        text = " ".join(r.warnings)
        if expect:
            assert r.status == "unidentifiable"
            assert "p1" in r.std_not_meaningful
            assert "not identifiable" in text and "p1" in text and "levels" in text
            assert r.to_dict()["std_not_meaningful"] == list(r.std_not_meaningful)
        else:
            assert r.status == "converged" and not r.std_not_meaningful
            assert "not identifiable" not in text


def test_linear_resampling_of_a_jittered_record_keeps_the_estimates() -> None:
    rng = np.random.default_rng(5)
    v = np.repeat(rng.uniform(0, 100, 40), 25)
    steps = 1.0 + rng.uniform(-0.01, 0.02, v.size)  # Arduino-like: 0.99 .. 1.02 s
    even = fit(PLATE.structure, irregular_record(PLATE, v, np.ones(v.size), noise_std_c=0.05, seed=3))
    jittered = irregular_record(PLATE, v, steps, noise_std_c=0.05, seed=3)
    with pytest.raises(IdentificationError, match="uneven sample time"):
        fit(PLATE.structure, jittered)
    regular, info = resample(jittered, "linear")
    assert 0.5 < info.jitter_percent < 1.5 and info.worst_percent < 2.1
    np.testing.assert_allclose(np.diff(regular.t_s), info.dt_s)
    again = fit(PLATE.structure, regular)
    for k in PLATE.params:
        assert abs(again.params[k] - even.params[k]) < even.std[k]
    held, _ = resample(jittered, "zoh")  # keeps the input's levels
    assert set(np.unique(held.voltage_v)) <= set(np.unique(v))
    assert not set(np.unique(regular.voltage_v)) <= set(np.unique(v))


def test_a_gap_is_refused_with_its_size_and_split_at_gaps_cuts_there() -> None:
    t = np.r_[np.arange(100.0), np.arange(110.0, 210.0)]
    d = Dataset(t, np.r_[np.zeros(50), np.ones(150)], np.linspace(20, 30, t.size))
    with pytest.raises(IdentificationError, match=r"gap of 11 s .*data row 101.*split_at_gaps"):
        resample(d, "linear")
    parts = split_at_gaps(d)
    assert [len(p) for p in parts] == [100, 100]


def test_foreign_csv_columns_units_and_dt(tmp_path) -> None:
    path = tmp_path / "arduino.csv"
    path.write_text("pwm;temp_F\n0;70.1\n128;70.5\n128;71.9\n", encoding="utf-8")
    d = read_record(path, input_column="pwm", output_column="temp_F", dt_s=1.0, units={"output": "degF"})
    np.testing.assert_allclose(d.t_s, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(d.voltage_v, [0, 128, 128])
    assert d.meta["output_unit"] == "degF"
    with pytest.raises(
        ConfigError, match=r"--input-column 'heater' is not a column; the header has pwm, temp_F"
    ):
        read_record(path, input_column="heater", output_column="temp_F", dt_s=1.0)


def test_starts_at_rest_tells_a_settled_start_from_a_transient() -> None:
    v = random_steps(600, seed=4, low=0.0, high=80.0)
    rest = irregular_record(PLATE, v, np.ones(v.size), noise_std_c=0.05)
    mid = irregular_record(
        PLATE, np.r_[np.full(100, 90.0), v], np.ones(v.size + 100), noise_std_c=0.05, skip=100
    )
    assert starts_at_rest(rest.temperature_c)
    assert not starts_at_rest(mid.temperature_c)

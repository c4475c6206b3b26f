"""Bad data and bad options give a clear error, never a silent wrong answer."""

from __future__ import annotations

import numpy as np
import pytest
from identify_helpers import model4, simulated_dataset

from thermo_casadi.dataset import Dataset, read_dataset, write_dataset
from thermo_casadi.errors import ConfigError, IdentificationError
from thermo_casadi.identify import FitOptions, fit
from thermo_casadi.model import Structure

M4 = Structure(n=2, m=2, input="v2")


def _good(n: int = 600) -> Dataset:
    return simulated_dataset(model4(), n=n, seed=1, noise_c=0.05)


def _with(d: Dataset, **arrays) -> Dataset:
    cols = {"t_s": d.t_s, "voltage_v": d.voltage_v, "temperature_c": d.temperature_c}
    cols.update(arrays)
    return Dataset(cols["t_s"], cols["voltage_v"], cols["temperature_c"])


def test_nan_in_the_temperature_is_refused_with_its_row():
    d = _good()
    y = d.temperature_c.copy()
    y[123] = np.nan
    with pytest.raises(IdentificationError, match=r"temperature_c has 1 NaN.*row 124"):
        fit(M4, _with(d, temperature_c=y))


def test_non_increasing_time_is_refused():
    d = _good()
    t = d.t_s.copy()
    t[50] = t[49]
    with pytest.raises(IdentificationError, match=r"time does not increase at data row 51"):
        fit(M4, _with(d, t_s=t))


def test_uneven_sample_time_is_refused():
    d = _good()
    t = d.t_s.copy()
    t[300:] += 0.5  # a gap in the log
    with pytest.raises(IdentificationError, match=r"uneven sample time.*resample"):
        fit(M4, _with(d, t_s=t))


def test_constant_input_is_reported_as_not_identifiable():
    d = _good()
    with pytest.raises(IdentificationError, match=r"constant.*not identifiable"):
        fit(M4, _with(d, voltage_v=np.full(len(d), 2.5)))


def test_too_few_samples_are_refused():
    with pytest.raises(IdentificationError, match=r"too few samples: 25 .* need at least 30"):
        fit(M4, _good(25))


def test_missing_column_in_a_csv_names_the_file_and_the_column(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("t_s,voltage_v\n0,1\n0.055,1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"log.csv: missing column\(s\) temperature_c"):
        read_dataset(path)


def test_sidecar_sample_time_that_disagrees_with_the_time_column_is_refused(tmp_path):
    d = _good()
    path = write_dataset(Dataset(d.t_s, d.voltage_v, d.temperature_c, meta={"dt_s": 0.1}), tmp_path / "a.csv")
    with pytest.raises(IdentificationError, match=r"sidecar says dt_s = 0.1"):
        fit(M4, read_dataset(path))


def test_experiments_with_different_sample_times_cannot_be_fitted_jointly():
    d = _good()
    other = Dataset(d.t_s * 2, d.voltage_v, d.temperature_c)
    with pytest.raises(IdentificationError, match=r"differs from .* a joint fit needs one sample time"):
        fit(M4, [d, other])


def test_collinear_parameters_are_flagged_in_the_result():
    d = _good()
    # a binary 0 / 1 V input with u = v: q = u (1 + p1 + p2) on {0, 1}, so p1 and p2 only act together
    v = np.where(d.voltage_v > 2.0, 1.0, 0.0)
    truth = model4()
    y = truth.replace(params={**truth.params}).simulate(v).temperature_c
    start = {"a1": 2.6, "a2": 0.28, "b1": 9.8, "b2": 2.2, "p1": 0.01, "p2": 0.001}
    result = fit(Structure(n=2, m=3, input="v"), Dataset(d.t_s, v, y), FitOptions(start=start))
    assert any("p1" in w and "p2" in w for w in result.warnings), result.warnings


def test_fixing_every_parameter_leaves_nothing_to_estimate():
    fixed = {k: 1.0 for k in M4.param_names}
    with pytest.raises(IdentificationError, match=r"nothing to estimate"):
        fit(M4, _good(), FitOptions(fixed=fixed, ambient_c=25.0))


def test_unknown_parameter_names_in_options_are_refused():
    with pytest.raises(IdentificationError, match=r"fixed.p3: not a parameter .* a1, a2, b1, b2, p1"):
        fit(M4, _good(), FitOptions(fixed={"p3": 0.0}))
    with pytest.raises(IdentificationError, match=r"initial_state = 'stedy'"):
        FitOptions(initial_state="stedy")


def test_start_values_that_cannot_be_simulated_are_refused():
    start = {"a1": 1e15, "a2": 0.28, "b1": 9.8, "b2": 2.2, "p1": 0.01}
    with pytest.raises(IdentificationError, match="start values cannot be simulated"):
        fit(M4, _good(), FitOptions(start=start))

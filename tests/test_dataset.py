"""Dataset CSV + sidecar: round trip and clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.dataset import Dataset, read_dataset, write_dataset
from thermo_casadi.errors import ConfigError


def test_round_trip_keeps_columns_and_metadata(tmp_path: Path) -> None:
    t = np.arange(5) * 0.055
    ds = Dataset(
        t,
        np.linspace(0, 3, 5),
        25 + t,
        columns={"setpoint_c": np.full(5, 55.0)},
        meta={"dt_s": 0.055, "fan": "always_on"},
    )
    back = read_dataset(write_dataset(ds, tmp_path / "a.csv"))
    np.testing.assert_allclose(back.temperature_c, ds.temperature_c, rtol=1e-10)
    np.testing.assert_allclose(back.column("setpoint_c"), 55.0)
    assert back.meta["fan"] == "always_on" and back.dt_s == 0.055
    assert back.column_names == ("t_s", "voltage_v", "temperature_c", "setpoint_c")


def test_missing_column_and_bad_cell_are_located(tmp_path: Path) -> None:
    p = tmp_path / "b.csv"
    p.write_text("t_s,voltage_v\n0,1\n")
    with pytest.raises(ConfigError, match=r"b\.csv: missing column\(s\) temperature_c"):
        read_dataset(p)
    p.write_text("t_s,voltage_v,temperature_c\n0,1,25\n0.055,x,25\n")
    with pytest.raises(ConfigError, match=r"b\.csv: line 3, column 'voltage_v' = 'x': expected a number"):
        read_dataset(p)
    with pytest.raises(ConfigError, match=r"dataset file not found"):
        read_dataset(tmp_path / "none.csv")


def test_columns_must_have_equal_length() -> None:
    with pytest.raises(ConfigError, match="column 'voltage_v' has 2 values, t_s has 3"):
        Dataset(np.arange(3.0), np.zeros(2), np.zeros(3))

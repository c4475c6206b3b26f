"""``experiment`` then ``identify`` on the TCLab emulator: datasets and models name their input."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from tclab_helpers import REPO, cli, lab

from thermo_casadi.dataset import read_dataset
from thermo_casadi.errors import ConfigError
from thermo_casadi.model import load_model

STEP = "name: lab_step\nduration_s: 200\ninput: {kind: step, v0_pct: 0, v1_pct: 60, at_s: 10}\n"
#: The DC gain (C per %) of the model shipped for the default emulator (configs/models/tclab_heater1.yaml).
MODEL_GAIN = load_model(REPO / "configs" / "models" / "tclab_heater1.yaml").dc_gain()
PRBS = (
    "name: lab_prbs\nduration_s: 1200\ninput: {kind: prbs, low_pct: 20, high_pct: 70, bit_s: 60, order: 7}\n"
)


def experiment(tmp_path: Path, text: str, *extra: str) -> tuple[subprocess.CompletedProcess[str], Path]:
    cfg = tmp_path / f"exp{len(list(tmp_path.glob('exp*.yaml')))}.yaml"
    cfg.write_text(text)
    r = cli(
        "experiment", str(cfg), "--device", lab(tmp_path), "--out", str(tmp_path / "data"), "--quiet", *extra
    )
    name = yaml.safe_load(text)["name"]
    return r, tmp_path / "data" / f"{name}.csv"


def test_a_step_on_the_emulator_is_a_dataset_in_heater_percent_with_the_boards_sample_time(
    tmp_path: Path,
) -> None:
    r, path = experiment(tmp_path, STEP, "--heater2", "15")
    assert r.returncode == 0, r.stderr
    header = next(csv.reader(path.open()))
    assert header[:6] == ["t_s", "heater1_pct", "temperature_c", "command_pct", "heater2_pct", "t2_c"]
    assert "voltage_v" not in header and "adc_code" not in header
    side = yaml.safe_load(path.with_suffix(".yaml").read_text())
    assert (side["input_column"], side["input_unit"], side["dt_s"]) == ("heater1_pct", "%", 1.0)
    assert side["channels"]["output"] == {"name": "T1", "unit": "C"}
    ds = read_dataset(path)
    assert ds.input_column == "heater1_pct" and ds.dt_s == 1.0
    assert np.array_equal(ds.voltage_v, np.where(ds.t_s >= 10, 60.0, 0.0))  # the plan, applied
    assert np.all(ds.column("heater2_pct") == 15.0)
    assert ds.temperature_c[-1] > ds.temperature_c[0] + 10.0


def test_experiment_then_identify_gives_a_model_in_heater_percent(tmp_path: Path) -> None:
    r, path = experiment(tmp_path, PRBS)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "id"
    r = cli(
        "identify",
        "--data",
        str(path),
        "--structure",
        "n=2,m=1,input=v,zero=false,name=lab",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "units: input %, output C, time s" in r.stdout
    model = load_model(out / "models" / "lab.yaml")
    assert model.input_channel == {"column": "heater1_pct", "unit": "%"}
    # the same emulator's gain as the shipped model identified on an hour of its steps (docs/tclab.md)
    assert model.dc_gain() == pytest.approx(MODEL_GAIN, rel=0.15)
    shown = cli("model", "show", str(out / "models" / "lab.yaml"))
    assert "input      heater1_pct (%)" in shown.stdout and " C/% (of q)" in shown.stdout, shown.stdout


def test_replay_of_a_recorded_heater_percent_column_plays_it_back(tmp_path: Path) -> None:
    r, step = experiment(tmp_path, STEP)
    assert r.returncode == 0, r.stderr
    replay = f"name: lab_replay\nduration_s: 200\ninput: {{kind: replay, csv: {step}, column: heater1_pct}}\n"
    r, path = experiment(tmp_path, replay)
    assert r.returncode == 0, r.stderr
    played, recorded = read_dataset(path), read_dataset(step)
    assert played.input_column == "heater1_pct"
    assert np.array_equal(played.voltage_v, recorded.voltage_v)
    assert played.temperature_c == pytest.approx(recorded.temperature_c, abs=0.2)  # same plant, same seed


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "name: v\nduration_s: 20\ninput: {kind: step, v0_v: 0, v1_v: 2, at_s: 5}\n",
            "input in V, but tclabsim://",
        ),
        (
            "name: p\nduration_s: 20\npi: {kc_v2_per_c: 0.2, ti_s: 0.4, setpoints: [[0, 40]]}\n",
            "pi: the experiment's PI works on the heater voltage squared",
        ),
        (
            "name: big\nduration_s: 20\ninput: {kind: step, v0_pct: 0, v1_pct: 120, at_s: 5}\n",
            "input.v1_pct = 120: expected a finite number >= 0, <= 100",
        ),
    ],
)
def test_an_input_the_tclab_cannot_take_is_one_line(tmp_path: Path, text: str, message: str) -> None:
    r, path = experiment(tmp_path, text)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not path.exists()


def test_a_sidecar_naming_an_input_the_csv_lacks_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "d.csv"
    path.write_text("t_s,voltage_v,temperature_c\n0,1,25\n1,1,26\n")
    path.with_suffix(".yaml").write_text("input_column: heater1_pct\n")
    with pytest.raises(ConfigError, match=r"missing column\(s\) heater1_pct; the sidecar's input_column"):
        read_dataset(path)

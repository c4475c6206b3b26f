"""The experiment command end to end on the simulated board, its signals and its files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.board import default_sim_config, open_board
from thermo_casadi.cli import main
from thermo_casadi.config import ConfigReader
from thermo_casadi.dataset import read_dataset
from thermo_casadi.errors import ConfigError
from thermo_casadi.experiment import load_experiment, prbs_bits, run_experiment
from thermo_casadi.experiment.config import experiment_from_reader
from thermo_casadi.experiment.signals import multilevel
from thermo_casadi.model import default_model

EXPERIMENTS = Path(__file__).resolve().parents[1] / "configs" / "experiments"


def test_step_experiment_end_to_end(tmp_path: Path) -> None:
    cfg = EXPERIMENTS / "step_model4.yaml"
    assert main(["experiment", str(cfg), "--out", str(tmp_path), "--quiet"]) == 0
    ds = read_dataset(tmp_path / "step_2v25_to_3v.csv")
    for col in ("adc_code", "dac_code", "fan", "command_v"):
        assert col in ds.column_names
    assert ds.meta["fan_policy"] == "always_on" and ds.meta["dt_s"] == 0.055
    assert ds.meta["plant"]["name"] == "paper_model4" and ds.meta["stop_reason"] == "completed"
    assert len(ds) == round(70 / 0.055) and np.all(ds.column("fan") == 1)
    # plausible values: model 4 settles at 67.9 C for 2.25 V, jumps towards 104.9 C for 3.0 V
    k = round(40 / 0.055)
    assert ds.temperature_c[k - 1] == pytest.approx(default_model().steady_temperature(2.25), abs=0.3)
    assert ds.temperature_c[k + 18] > 80.0  # the fast "jump" within 1 s
    assert ds.temperature_c[-1] == pytest.approx(default_model().steady_temperature(3.0), abs=1.5)
    assert np.unique(ds.voltage_v) == pytest.approx([2.25, 3.0], abs=0.001)  # quantised by the 12-bit DAC
    summary = json.loads((tmp_path / "step_2v25_to_3v.json").read_text())
    assert summary["samples"] == len(ds) and summary["stop_reason"] == "completed"
    assert (tmp_path / "step_2v25_to_3v.png").stat().st_size > 20_000


def test_pi_experiment_tracks_set_points_and_records_them(tmp_path: Path) -> None:
    cfg = tmp_path / "pi.yaml"
    cfg.write_text(
        "name: pi\nduration_s: 40\nfan: cooling\n"
        "pi: {kc_v2_per_c: 0.2, ti_s: 0.4, setpoints: [[0, 55], [15, 95], [28, 60]]}\n"
    )
    assert (
        main(
            [
                "experiment",
                str(cfg),
                "--plant",
                str(EXPERIMENTS.parent / "plants" / "chip_network.yaml"),
                "--out",
                str(tmp_path),
                "--quiet",
            ]
        )
        == 0
    )
    ds = read_dataset(tmp_path / "pi.csv")
    t, sp = ds.temperature_c, ds.column("setpoint_c")
    for t_end, target in ((15, 55), (28, 95), (40, 60)):
        assert t[round(t_end / 0.055) - 2] == pytest.approx(target, abs=1.0)
    v, fan = ds.voltage_v, ds.column("fan")
    assert np.all(v <= 4.0) and np.all(v >= 0)  # chip_network's supply limit
    k = round(28 / 0.055)
    assert fan[k + 2] == 1 and fan[k - 1] == 0 and fan[round(10 / 0.055)] == 0  # on while cooling to 60 C
    assert fan[-1] == 0  # off again once within 1 C of the set point
    assert ds.meta["plant"]["kind"] == "thermal_network" and ds.meta["fan_policy"] == "cooling"
    assert sp[0] == 55 and sp[-1] == 60


def test_interrupt_switches_the_heater_off_and_keeps_the_samples() -> None:
    cfg = load_experiment(EXPERIMENTS / "step_model4.yaml")

    def progress(k, n, reading, sp, v):
        if k >= 200:
            raise KeyboardInterrupt

    with open_board("sim") as board:
        result = run_experiment(board, cfg, progress)
        assert board.simulator.firmware.dac_code == 0  # off before close()
    assert result.stop_reason == "interrupted" and result.samples > 200


def test_ctrl_c_on_the_command_saves_the_data(tmp_path: Path) -> None:
    cfg = tmp_path / "long.yaml"
    cfg.write_text("name: long\nduration_s: 60\ninput: {kind: step, v0_v: 0, v1_v: 2.0, at_s: 0.5}\n")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "thermo_casadi",
            "experiment",
            str(cfg),
            "--clock",
            "realtime",
            "--out",
            str(tmp_path),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert "experiment long" in proc.stderr.readline()
    time.sleep(1.5)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130, err
    assert "heater off, data saved" in err
    ds = read_dataset(tmp_path / "long.csv")
    assert 5 < len(ds) < 60 / 0.055 and ds.meta["stop_reason"] == "interrupted"
    assert ds.temperature_c[-1] > 30  # it was heating when stopped


def test_software_limit_stops_the_run_with_a_safety_trip(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    cfg = tmp_path / "hot.yaml"
    cfg.write_text(
        "name: hot\nduration_s: 30\nmax_temperature_c: 80\n"
        "input: {kind: step, v0_v: 3.5, v1_v: 3.5, at_s: 0}\n"
    )
    assert main(["experiment", str(cfg), "--out", str(tmp_path), "--quiet"]) == 3
    assert "safety trip: over_temperature" in capsys.readouterr().err
    ds = read_dataset(tmp_path / "hot.csv")
    assert ds.temperature_c[-1] > 80 and np.all(ds.temperature_c[:-1] <= 80)


def test_sensor_fault_stops_the_run(tmp_path: Path) -> None:
    faults = tmp_path / "f.yaml"
    faults.write_text("sensor_open_at_s: 2.0\n")
    cfg = EXPERIMENTS / "step_model4.yaml"
    assert main(["experiment", str(cfg), "--faults", str(faults), "--out", str(tmp_path), "--quiet"]) == 3
    ds = read_dataset(tmp_path / "step_2v25_to_3v.csv")
    assert np.isnan(ds.temperature_c[-1]) and ds.meta["stop_reason"] == "sensor_fault"


def test_prbs_is_maximal_length() -> None:
    bits = prbs_bits(2 * 511, order=9)
    assert np.array_equal(bits[:511], bits[511:]) and bits[:511].sum() == 256  # 2^(n-1) ones per period
    assert all(not np.array_equal(bits[:511], np.roll(bits[:511], s)) for s in range(1, 511))


def test_multilevel_never_repeats_a_level() -> None:
    v = multilevel(1000, 0.055, [0.0, 1.0, 2.0], hold_s=0.55, seed=4)
    blocks = v[::10]
    assert set(blocks) == {0.0, 1.0, 2.0} and np.all(np.diff(blocks) != 0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("duration_s: 10\n", "exactly one of 'input'"),
        (
            "duration_s: 10\ninput: {kind: stepp}\n",
            r"expected one of step, prbs, multilevel, schedule, replay \(did you mean 'step'\?\)",
        ),
        (
            "duration_s: 10\ninput: {kind: step, v0_v: 1, v1_v: 7, at_s: 1}\n",
            r"input.v1_v = 7: expected a finite number >= 0, <= 5",
        ),
        (
            "duration_s: 10\nfan: sometimes\ninput: {kind: step, v0_v: 1, v1_v: 2, at_s: 1}\n",
            "fan = 'sometimes'",
        ),
        ("duration_s: 10\npi: {kc_v2_per_c: 0.2, ti_s: 0.4, setpoints: [[1, 55]]}\n", "starting at time 0"),
    ],
)
def test_bad_experiment_files(text: str, message: str) -> None:
    import yaml

    with pytest.raises(ConfigError, match=message):
        experiment_from_reader(ConfigReader(yaml.safe_load(text), "exp.yaml"))


def test_shipped_experiment_configs_load() -> None:
    files = sorted(EXPERIMENTS.glob("*.yaml"))
    assert len(files) >= 3
    modes = {load_experiment(f).mode for f in files}
    assert modes == {"open_loop", "pi"}
    assert default_sim_config().kind == "hammerstein"


def test_a_board_lost_mid_run_keeps_the_data_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    faults = tmp_path / "dead.yaml"
    faults.write_text("stop_answering_at_s: 3.0\n")
    cfg = EXPERIMENTS / "step_model4.yaml"
    assert main(["experiment", str(cfg), "--faults", str(faults), "--out", str(tmp_path), "--quiet"]) == 2
    assert "no reply to Exchange" in capsys.readouterr().err
    ds = read_dataset(tmp_path / "step_2v25_to_3v.csv")
    assert len(ds) == 55 and ds.meta["stop_reason"] == "board_error"  # samples at 0 .. 2.97 s


def test_plant_options_are_refused_for_a_real_port(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    cfg = EXPERIMENTS / "step_model4.yaml"
    plant = EXPERIMENTS.parent / "plants" / "chip_network.yaml"
    assert main(["experiment", str(cfg), "--device", "/dev/ttyUSB7", "--plant", str(plant)]) == 2
    assert "plant and faults apply to device 'sim' only" in capsys.readouterr().err

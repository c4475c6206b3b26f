"""``thermo-casadi run`` on the TCLab emulator: channels, sample time and trips from the board."""

from __future__ import annotations

import csv
import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from tclab_helpers import GAINS, cli, lab

from thermo_casadi.interfaces import ControlOutput
from thermo_casadi.pcr.program import load_program
from thermo_casadi.pcr.progress import ProgressLine
from thermo_casadi.pcr.sequencer import ProgramSequencer
from thermo_casadi.runtime.loop import Sample, SetpointCommand

PROGRAM = """\
name: tclab steps
stages:
  - name: holds
    steps:
      - {name: warm, temperature_c: 35, hold_s: 300}
      - {name: cool, temperature_c: 30, hold_s: 100}
"""


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    program = tmp_path / "tclab_steps.yaml"
    program.write_text(PROGRAM)
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps(GAINS))
    return {"program": program, "gains": gains}


def rows_of(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.open()))


def test_run_on_the_emulator_takes_names_units_and_sample_time_from_the_board(
    tmp_path: Path, files: dict[str, Path]
) -> None:
    out = tmp_path / "run"
    r = cli(
        "run", str(files["program"]), "--device", lab(tmp_path),
        "--controller", f"linear_pi:{files['gains']}", "--heater2", "10", "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "completed: " in r.stdout and "wrote " in r.stdout
    rows = rows_of(out / "log.csv")
    assert list(rows[0])[4:8] == ["heater1_pct", "command_pct", "heater2_pct", "t2_c"]
    control = [x for x in rows if not x["record"]]
    assert [float(x["t_s"]) for x in control[:3]] == [0.0, 1.0, 2.0]  # the board's 1 s
    assert max(float(x["heater1_pct"]) for x in control) <= 100.0
    assert {float(x["heater2_pct"]) for x in control} == {10.0}
    # held at 35 C after settling: within 0.5 C over the last two minutes of the warm hold
    hold = [float(x["temperature_c"]) for x in control if x["step_name"] == "warm"][-120:]
    assert len(hold) == 120 and max(abs(t - 35.0) for t in hold) < 0.5
    run = yaml.safe_load((out / "run.yaml").read_text())
    assert run["channels"]["input"] == {"name": "heater1", "unit": "%", "column": "heater1_pct"}
    assert run["settings"]["dt_s"] == 1.0 and run["settings"]["v_max_v"] == 100.0
    assert run["safety_limits"]["from"] == "board defaults"
    assert run["safety_limits"]["max_temperature_c"] == 70.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["run"]["samples"] == len(control)
    assert metrics["input"] == {"column": "heater1_pct", "name": "heater1", "unit": "%"}
    assert (out / "report.png").stat().st_size > 10_000
    assert rows[-1]["record"] == "heater_off" and float(rows[-1]["heater2_pct"]) == 0.0


def test_a_stuck_t1_trips_the_run_with_the_reading_in_the_log(tmp_path: Path, files: dict[str, Path]) -> None:
    out = tmp_path / "run"
    # a set point far above the frozen reading: the integral moves heater 1 by more than the stuck
    # check's 20 % within its 60 s (with T1 frozen, only the PI's integral moves the heater)
    program = tmp_path / "far.yaml"
    program.write_text(PROGRAM.replace("temperature_c: 35", "temperature_c: 60"))
    r = cli(
        "run", str(program), "--device", lab(tmp_path, "{stuck_sensor_at_s: 0.0}"),
        "--controller", f"linear_pi:{files['gains']}", "--out", str(out), "--no-plots",
    )  # fmt: skip
    assert r.returncode == 3, r.stderr
    assert "SAFETY TRIP: sensor_stuck: T1 read" in r.stderr
    rows = rows_of(out / "log.csv")
    assert [x["record"] for x in rows[-2:]] == ["trip", "heater_off"]
    assert rows[-2]["temperature_c"] == rows[-3]["temperature_c"]  # the frozen reading that tripped
    assert float(rows[-1]["heater1_pct"]) == 0.0 and float(rows[-1]["heater2_pct"]) == 0.0
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    assert [e["reason"] for e in events if e["event"] == "trip"] == ["sensor_stuck"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--dt", "0.2"], "--dt: 0.2: expected a finite number >= 0.5 (s)"),
        (["--device", "sim", "--dt", "1"], "sim: --dt and --heater2 apply to a TCLab"),
        (["--heater2", "150"], "--heater2: 150: expected a finite number >= 0 and <= 100 (%)"),
    ],
)
def test_a_bad_sample_time_or_heater2_is_one_line_before_any_heater(
    tmp_path: Path, files: dict[str, Path], extra: list[str], message: str
) -> None:
    device = [] if "--device" in extra else ["--device", lab(tmp_path)]
    r = cli("run", str(files["program"]), *device, *extra, "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "run" / "log.csv").exists()


def test_the_progress_line_shows_the_input_in_its_unit(files: dict[str, Path]) -> None:
    program = load_program(files["program"])
    stream = io.StringIO()
    line = ProgressLine(program, ProgramSequencer(program), stream=stream, force=True, input_unit="%")
    cmd = SetpointCommand(35.0, 35.0, step_name="warm")
    line(Sample(3, 3.0, cmd, 24.5, ControlOutput(42.0), False, None))  # type: ignore[arg-type]
    assert "24.50 C ->  35.0 C |  42.0 % |" in stream.getvalue() and " V " not in stream.getvalue()


def test_sigterm_mid_run_ends_it_with_both_heaters_off_and_the_folder_written(
    tmp_path: Path, files: dict[str, Path]
) -> None:
    out = tmp_path / "run"
    argv = [
        sys.executable, "-m", "thermo_casadi", "run", str(files["program"]),
        "--device", lab(tmp_path) + "&clock=realtime", "--controller", f"linear_pi:{files['gains']}",
        "--heater2", "30", "--out", str(out), "--no-plots",
    ]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "log.csv"
    deadline = time.monotonic() + 120  # a hang guard, not a timing check
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 4):
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    rows = rows_of(log)
    assert rows[-1]["record"] == "heater_off"
    assert float(rows[-1]["heater1_pct"]) == 0.0 and float(rows[-1]["heater2_pct"]) == 0.0
    assert float(rows[-2]["heater2_pct"]) == 30.0  # it was on until the stop
    assert json.loads((out / "metrics.json").read_text())["status"] == "interrupted"

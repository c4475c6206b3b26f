"""The GUI and ``compare`` on the TCLab emulator: names, units, limits and sample time from the board."""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from pathlib import Path

import pytest
from tclab_helpers import GAINS, MODEL, cli, lab

from thermo_casadi.board.tclab_board import tclab_channels
from thermo_casadi.channels import daq_channels
from thermo_casadi.config import ConfigReader
from thermo_casadi.control.law import Gains
from thermo_casadi.gui.labels import labels_for, now_text
from thermo_casadi.gui.live import LiveRun
from thermo_casadi.model import model_from_reader
from thermo_casadi.pcr.program import program_from_dict

PROGRAM = {
    "name": "lab",
    "stages": [{"name": "s", "steps": [{"name": "warm", "temperature_c": 30, "hold_s": 60}]}],
}


def test_the_windows_words_come_from_the_channels_and_the_daq_boards_stay() -> None:
    daq, lab_words = labels_for(daq_channels()), labels_for(tclab_channels())
    words = [(w.output, w.input, w.input_axis, w.q_axis, w.kc_unit) for w in (daq, lab_words)]
    assert words == [
        ("temperature", "heater voltage v", "voltage (V)", "q (V²)", "V²/°C"),
        ("T1", "heater1", "heater1 (%)", "q (model input, %)", "%/°C"),
    ]
    latest = {"t_s": 3.0, "setpoint_c": 40.0, "temperature_c": 25.5, "voltage_v": 42.0, "q": 42.0}
    assert "u    42.00 %" in now_text(latest, lab_words, None, False)
    assert "v    1.000 V" in now_text({**latest, "voltage_v": 1.0}, daq, None, False)


def test_a_live_run_on_the_emulator_logs_heater_percent_with_the_boards_limits(tmp_path: Path) -> None:
    model = model_from_reader(ConfigReader(MODEL))
    live = LiveRun(
        lab(tmp_path),
        realtime=False,
        model=model,
        out_root=tmp_path / "runs",
        program=program_from_dict(PROGRAM),
        plots=False,
        gains=Gains(2.39, 73.9),
        heater2_pct=25.0,
    )
    try:
        assert live.channels.input_column == "heater1_pct"  # known before the board is open
        run_dir = live.start()
        deadline = time.monotonic() + 120  # a hang guard, not a timing check
        while live.running and time.monotonic() < deadline:
            time.sleep(0.05)
        result = live.stop()
        status = live.status()
    finally:
        live.close()
    assert result is not None and result.status == "completed", status["error"]
    assert status["trip_above_c"] == 70.0 and status["gains"] == (2.39, 73.9)
    rows = list(csv.DictReader((run_dir / "log.csv").open()))
    assert list(rows[0])[4:8] == ["heater1_pct", "command_pct", "heater2_pct", "t2_c"]
    assert {float(r["heater2_pct"]) for r in rows if not r["record"]} == {25.0}
    assert rows[-1]["record"] == "heater_off" and float(rows[-1]["heater2_pct"]) == 0.0


def _run(tmp_path: Path, name: str, gains: Path, program: Path, *extra: str) -> Path:
    out = tmp_path / name
    r = cli(
        "run",
        str(program),
        "--device",
        lab(tmp_path),
        "--controller",
        f"linear_pi:{gains}",
        "--out",
        str(out),
        "--no-plots",
        *extra,
    )
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    gains, program = tmp_path / "gains.json", tmp_path / "program.yaml"
    gains.write_text(json.dumps(GAINS))
    program.write_text(json.dumps(PROGRAM))  # JSON is YAML
    return gains, program


def test_compare_two_tclab_runs_and_refuse_mixing_them_with_a_daq_run(
    tmp_path: Path, files: tuple[Path, Path], repo: Path
) -> None:
    gains, program = files
    a = _run(tmp_path, "a", gains, program)
    b = _run(tmp_path, "b", gains, program, "--heater2", "40")
    r = cli("compare", str(a), str(b), "--out", str(tmp_path / "cmp"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cmp" / "compare.png").stat().st_size > 10_000
    daq = tmp_path / "daq"
    r = cli(
        "run", str(repo / "configs/pcr/short_pcr.yaml"), "--out", str(daq), "--no-plots", "--final-hold", "0"
    )
    assert r.returncode == 0, r.stderr
    r = cli("compare", str(a), str(daq), "--out", str(tmp_path / "mixed"))
    assert r.returncode == 2
    assert "compare: the runs have different inputs" in r.stderr and "heater1_pct" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="Xvfb not installed (.ci/run installs it)")
def test_the_window_on_the_emulator_runs_and_screenshots(
    tmp_path: Path, files: tuple[Path, Path], display: str
) -> None:
    from PIL import Image

    gains, program = files
    shot = tmp_path / "gui.png"
    out = tmp_path / "runs"
    r = cli(
        "gui", "--device", lab(tmp_path), "--program", str(program), "--gains", str(gains), "--autostart",
        "--screenshot", str(shot), "--screenshot-after", "3", "--quit-after", "4", "--no-dialogs",
        "--out", str(out),
        env={**os.environ, "DISPLAY": display},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    for sign in ("Traceback", "TclError", "Exception in Tkinter callback"):
        assert sign not in r.stderr, r.stderr
    colors = Image.open(shot).convert("RGB").getcolors(maxcolors=1 << 20)
    assert colors is not None and len(colors) > 100
    (run_dir,) = [p for p in out.iterdir() if p.name != "codegen"]
    header = (run_dir / "log.csv").read_text().splitlines()[0].split(",")
    assert header[4:8] == ["heater1_pct", "command_pct", "heater2_pct", "t2_c"]
    assert json.loads((run_dir / "metrics.json").read_text())["status"] == "stopped"

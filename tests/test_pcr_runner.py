"""The PCR runner's files, on a model-backed test board (the real board: test_pcr_sim.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from fakes import ModelBoard, ProportionalController

from thermo_casadi.cli import main
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.pcr.runlog import read_run_log
from thermo_casadi.pcr.runner import RunSettings, run_program

SHORT = {
    "name": "short",
    "stages": [
        {
            "cycles": 2,
            "steps": [
                {"name": "denature", "temperature_c": 90, "hold_s": 2},
                {"name": "anneal", "temperature_c": 60, "hold_s": 2},
            ],
        }
    ],
}


def test_run_folder_has_every_file(tmp_path: Path) -> None:
    res = run_program(
        program_from_dict(SHORT),
        ModelBoard(),
        ProportionalController(),
        tmp_path,
        metadata={"plant": {"kind": "test"}},
    )
    assert res.ok
    for name in ("log.csv", "events.jsonl", "run.yaml", "metrics.json", "report.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    run = yaml.safe_load((tmp_path / "run.yaml").read_text())
    assert run["program"]["name"] == "short" and run["plant"] == {"kind": "test"}
    assert run["software"]["name"] == "thermo_casadi" and run["settings"]["fan_policy"] == "always_on"
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "completed" and len(metrics["transitions"]) == 4
    assert len(metrics["hold_starts"]) == 4
    log = read_run_log(tmp_path / "log.csv")
    assert set(log["step_name"]) == {"denature", "anneal"}


def test_trip_mid_run_still_writes_metrics_and_report(tmp_path: Path) -> None:
    board = ModelBoard()
    board.dead_after = 100
    res = run_program(
        program_from_dict(SHORT), board, ProportionalController(), tmp_path, RunSettings(final_hold_s=None)
    )
    assert res.status == "tripped" and res.loop.trip_reason == "lost_board"
    assert board.voltage == 0.0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["trip"]["reason"] == "lost_board" and metrics["run"]["samples"] == 100
    assert (tmp_path / "report.png").exists()


def test_compare_command_table_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "report.png").write_bytes(b"an earlier run's picture")
        settings = RunSettings(plots=False)  # compare reads log.csv and metrics.json only
        run_program(
            program_from_dict(SHORT), ModelBoard(), ProportionalController(), tmp_path / name, settings
        )
        assert (tmp_path / name / "metrics.json").exists() and not (tmp_path / name / "report.png").exists()
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("run") and "overshoot C" in out
    data = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert [r["name"] for r in data["runs"]] == ["a", "b"]
    assert data["runs"][0]["run"] == data["runs"][1]["run"] | {
        "wall_s": data["runs"][0]["run"]["wall_s"],
        "overhead_us": data["runs"][0]["run"]["overhead_us"],
    }
    assert (tmp_path / "c" / "compare.png").stat().st_size > 10_000
    assert main(["compare", str(tmp_path)]) == 2  # not a run folder

"""``thermo-casadi demo --board tclab``: the TCLab workflow end to end on the lock-step emulator."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from thermo_casadi.cli import main

STEPS = ["01_experiment", "02_identify", "03_tune", "04_codegen", "05_run", "06_compare"]


@pytest.mark.slow
def test_demo_board_tclab_runs_the_workflow_and_checks_the_spec(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--board", "tclab", "--out", str(out), "--no-plots"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    ident = summary["identified"]
    # the emulator's T1 per heater-1 %: 0.66 C/% for the shipped model (docs/tclab.md), slow pole minutes
    assert 0.5 < ident["dc_gain_c_per_pct"] < 0.85
    assert 100.0 < max(ident["time_constants_s"]) < 250.0
    assert summary["gains"]["reference_tau_s"] == 30.0 and summary["gains"]["kc"] > 0
    assert summary["spec"] == {"max_overshoot_c": 1.0, "max_hold_error_c": 0.5, "hold_after_s": 120.0}
    for name in ("generated", "shipped_default"):
        run = summary["runs"][name]
        assert run["status"] == "completed" and run["in_spec"], run
        assert [s["to_c"] for s in run["steps"]] == [30.0, 50.0, 40.0]
        assert all(s["overshoot_c"] <= 1.0 and s["hold_error_c"] <= 0.5 for s in run["steps"])
    # the generated controller is the one codegen wrote, the comparison's the board's shipped default
    generated = yaml.safe_load((out / "05_run" / "run.yaml").read_text())["controller"]
    assert Path(generated["codegen_dir"]) == out / "04_codegen"
    default = yaml.safe_load((out / "06_compare" / "default" / "run.yaml").read_text())["controller"]
    assert Path(default["gains_file"]).name == "tclab_gains.json"
    files = set(summary["files"])
    for f in ("01_experiment/tclab_prbs.csv", "02_identify/models/tclab_n2.yaml", "03_tune/gains.json",
              "04_codegen/codegen.json", "05_run/metrics.json", "06_compare/default/metrics.json",
              "06_compare/compare.json", "summary.txt"):  # fmt: skip
        assert f in files, f
    assert "generated: completed, IN SPEC" in printed and "shipped_default: completed, IN SPEC" in printed
    assert "30.0 -> 50.0 C: settled after" in printed
    assert (
        printed.strip().splitlines()[-1].endswith(f"({', '.join(['summary.json', 'summary.txt', *STEPS])})")
    )


def test_demo_board_tclab_stops_at_a_failing_step_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    plant = tmp_path / "bad.yaml"
    plant.write_text("kind: tclab\nambient_c: hot\n")
    assert main(["demo", "--board", "tclab", "--plant", str(plant), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "thermo-casadi experiment exited" in err[0] and "ambient_c" in err[0]

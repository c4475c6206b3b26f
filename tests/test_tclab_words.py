"""On a TCLab the run's words come from its channels: its pace, its "error after a step", its input's unit."""

from __future__ import annotations

import json
from pathlib import Path

from tclab_helpers import GAINS, cli, lab

from thermo_casadi.cli.compare_cmd import format_table
from thermo_casadi.pcr.metrics import after_text, run_metrics, square_key

PROGRAM = """\
name: tclab words
stages:
  - name: holds
    steps:
      - {name: warm, temperature_c: 32, hold_s: 240}
"""


def test_a_tclab_run_says_its_board_its_delay_and_its_input_unit(tmp_path: Path) -> None:
    program, gains = tmp_path / "p.yaml", tmp_path / "gains.json"
    program.write_text(PROGRAM)
    gains.write_text(json.dumps(GAINS))
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        r = cli("run", str(program), "--device", lab(tmp_path), "--controller", f"linear_pi:{gains}",
                "--no-plots", "--out", str(out))  # fmt: skip
        assert r.returncode == 0, r.stderr
        runs.append(out)
    first = next(x for x in r.stdout.splitlines() if x.strip())
    assert "on the TCLab" in first and "on the chip" not in first
    assert "worst error 2 min after a step" in r.stdout and "3 s after" not in r.stdout
    run = json.loads((runs[0] / "metrics.json").read_text())["run"]
    assert run["error_after_s"] == 120.0
    assert "heater_pct2_s" in run and "heater_v2_s" not in run and run["heater_pct2_s"] > 0
    c = cli("compare", *map(str, runs), "--out", str(tmp_path / "cmp"))
    assert c.returncode == 0, c.stderr
    assert "err>120s C" in c.stdout.splitlines()[0]


def test_the_daq_boards_words_stay() -> None:
    log = {"t_s": [0.0, 1.0, 2.0, 3.0, 4.0], "target_c": [30.0] * 5, "temperature_c": [29.0, 30, 30, 30, 30],
           "voltage_v": [1.0] * 5}  # fmt: skip
    run = run_metrics(log)["run"]
    assert run["error_after_s"] == 3.0 and run["heater_v2_s"] == 5.0
    assert after_text(run) == "3 s" and after_text({"error_after_s": 120.0}) == "2 min"
    assert square_key("voltage_v") == "heater_v2_s" and square_key("heater1_pct") == "heater_pct2_s"
    assert format_table([("r", run)]).splitlines()[0].split() == [
        "run", "heat", "C/s", "cool", "C/s", "overshoot", "C", "err>3s", "C", "hold", "err", "C",
        "unsettled", "time", "s",
    ]  # fmt: skip

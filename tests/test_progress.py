"""Progress on long commands (a bar on a terminal, a line every ~5 s otherwise) and their ``--json``."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from thermo_casadi.cli import main
from thermo_casadi.progress import Progress


class FakeClock:
    """Monotonic seconds that move only when told."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_without_a_terminal_a_line_every_interval_and_one_at_the_end() -> None:
    clock, out = FakeClock(), io.StringIO()
    p = Progress("limits", 6, "transitions", stream=out, tty=False, clock=clock, heartbeat=False)
    for k in range(6):  # a transition every 2 s: lines at 6 s and 12 s, not at every update
        clock.t += 2.0
        p.update(k + 1, f"step {k}")
    p.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()  # no carriage returns piling up in a log
    assert lines == [
        "limits: 3/6 transitions (50 %), 6 s; step 2",
        "limits: 6/6 transitions (100 %), 12 s; step 5",
        "limits: 6/6 transitions (100 %), 12 s; step 5",
    ]


def test_the_heartbeat_writes_while_one_unit_of_work_runs_long() -> None:
    clock, out = FakeClock(), io.StringIO()
    p = Progress("robustness", 1000, "chips", stream=out, tty=False, clock=clock, heartbeat=False)
    for _ in range(4):  # one chunk of 20 s: the heartbeat (tick) reports every 5 s meanwhile
        clock.t += 5.0
        p.tick()
    assert out.getvalue().splitlines() == [f"robustness: 0/1000 chips (0 %), {s} s" for s in (5, 10, 15, 20)]
    p.close()


def test_on_a_terminal_a_bar_redrawn_in_place() -> None:
    clock, out = FakeClock(), io.StringIO()
    p = Progress("robustness", 4, "chips", stream=out, tty=True, clock=clock, heartbeat=False)
    clock.t += 1.0
    p.update(1)
    clock.t += 1.0
    p.update(2, "2 in spec")
    p.close()
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")  # one line, redrawn with \r
    assert "\rrobustness: [######..................] 1/4 chips, 1 s" in text
    assert "\rrobustness: [############............] 2/4 chips, 2 s; 2 in spec" in text


def test_the_heartbeat_thread_stops_on_close() -> None:
    out = io.StringIO()
    with Progress("x", 1, stream=out, tty=False, interval_s=0.01) as p:
        p.update(1)
    assert not p._thread.is_alive()
    done = out.getvalue()
    assert done.endswith("x: 1/1 (100 %), 0 s\n")


def test_limits_reports_progress_and_prints_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["limits", "--from", "55", "--to", "72", "--no-continuous", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)  # stdout is the JSON, nothing else
    assert summary == json.loads((tmp_path / "limits.json").read_text())
    assert summary["transitions"][0]["from_c"] == 55.0 and summary["transitions"][0]["to_c"] == 72.0
    assert "limits: 1/1 transitions (100 %)" in captured.err  # the progress line, not a terminal
    assert "transition" in captured.err  # the table moved to stderr


def test_robustness_prints_its_summary_as_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["robustness", "--spread", "paper_batch", "--samples", "3", "--workers", "1", "--no-plots"]
    assert main([*argv, "--out", str(tmp_path), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    full = json.loads((tmp_path / "robustness.json").read_text())
    assert summary["samples_run"] == full["samples_run"] == 3
    assert summary["fraction_in_spec"] == pytest.approx(full["fraction_in_spec"])
    assert summary["worst"]["index"] == full["worst"]["index"]
    assert "samples" not in summary  # the per-chip records stay in the file
    assert all(Path(f).is_file() for f in summary["files"])
    assert "robustness: 3/3 chips (100 %)" in captured.err


#: A two-step program short enough for a test that reads only what compare prints (the shipped
#: two_step's 35 cycles are 1,030 s of simulated time, ~9 s a run here).
SHORT_TWO_STEP = """name: short two-step
stages:
  - cycles: 2
    steps:
      - {name: denature, temperature_c: 95, hold_s: 1}
      - {name: anneal/extend, temperature_c: 60, hold_s: 2}
"""


def test_compare_prints_its_summary_as_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    program = tmp_path / "short_two_step.yaml"
    program.write_text(SHORT_TWO_STEP, encoding="utf-8")
    for name in ("a", "b"):
        assert main(["run", str(program), "--no-plots", "--out", str(tmp_path / name)]) == 0
    capsys.readouterr()
    runs = [str(tmp_path / "a"), str(tmp_path / "b")]
    assert main(["compare", *runs, "--out", str(tmp_path / "c"), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert [r["name"] for r in summary["runs"]] == ["a", "b"]
    assert summary == json.loads((tmp_path / "c" / "compare.json").read_text())
    assert "overshoot C" in captured.err

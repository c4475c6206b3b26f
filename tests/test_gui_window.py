"""A real window under Xvfb: launch, run the simulated board, screenshot, close mid-run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(
    shutil.which("Xvfb") is None, reason="Xvfb not installed (.ci/run installs it)"
)


@pytest.mark.slow
def test_window_runs_screenshots_and_closes_mid_run_safely(tmp_path: Path, display: str, repo: Path) -> None:
    from PIL import Image

    shot = tmp_path / "gui.png"
    out = tmp_path / "runs"
    env = {**os.environ, "DISPLAY": display}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "thermo_casadi",
            "gui",
            "--program",
            str(repo / "configs/pcr/paper_fig10.yaml"),
            "--autostart",
            "--screenshot",
            str(shot),
            "--screenshot-after",
            "3",
            "--quit-after",
            "4",  # real time from the run's start: ~70 samples, more than the 50 asserted below
            "--no-dialogs",
            "--out",
            str(out),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    # the GUI's own --screenshot, and a clean close: no callback fired into a destroyed window
    assert f"screenshot {shot}" in proc.stdout
    for sign in ("Traceback", "TclError", "invalid command name", "Exception in Tkinter callback"):
        assert sign not in proc.stderr, proc.stderr
    image = Image.open(shot).convert("RGB")
    assert image.size[0] >= 1000 and image.size[1] >= 600
    colors = image.getcolors(maxcolors=1 << 20)
    assert colors is not None and len(colors) > 100  # plots, text, widgets: not a blank window
    # closing the window mid-run: the run stopped, heater off, and its folder is complete
    (run_dir,) = [p for p in out.iterdir() if p.name != "codegen"]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "stopped" and metrics["run"]["samples"] > 50, metrics["trip"]
    events = [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines()]
    assert events[-1]["event"] == "end" and not any(e["event"] == "heater_off_failed" for e in events)
    lines = (run_dir / "log.csv").read_text().splitlines()
    # every control sample, then the one the stop came on and the board's answer to the heater-off
    assert len(lines) - 1 == metrics["run"]["samples"] + 2
    assert lines[-2].endswith(",end") and lines[-1].endswith(",heater_off")


#: In the window, not running: which step the schedule's fields show as rows are selected and redrawn.
FIELDS_CHECK = """
import json, sys, tkinter as tk
from thermo_casadi.gui.app import App
from thermo_casadi.gui.live import LiveRun
live = LiveRun(realtime=False, out_root=sys.argv[1], plots=False)
live.load_program(sys.argv[2])
root = tk.Tk()
app = App(root, live, dialogs=False)
app.refresh_schedule()
rows = [app.tree.item(i, "values") for i in app.tree.get_children()]
got = {"rows": [list(r) for r in rows], "first": [app.temp_var.get(), app.hold_var.get()]}
app.tree.selection_set("2")
app.on_select()  # what <<TreeviewSelect>> calls (no event loop here: it would redraw the plots)
got["selected"] = [app.temp_var.get(), app.hold_var.get()]
app.refresh_schedule()  # a redraw (a step change, an edit) keeps the selection and the fields
got["after_refresh"] = [list(app.tree.selection()), app.temp_var.get()]
app.temp_var.set("80")
app.refresh_schedule()
got["typed"] = app.temp_var.get()
app.on_close()
print(json.dumps(got))
"""


def test_the_schedule_fields_show_the_highlighted_row(tmp_path: Path, display: str, repo: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", FIELDS_CHECK, str(tmp_path), str(repo / "configs/pcr/paper_fig10.yaml")],
        env={**os.environ, "DISPLAY": display},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    first, third = got["rows"][0], got["rows"][2]
    assert got["first"] == [first[1], first[2]]  # not the window's 72 / 10 before anything is chosen
    assert got["selected"] == [third[1], third[2]]
    assert got["after_refresh"] == [["2"], third[1]]
    assert got["typed"] == "80"  # what the user typed is not overwritten by a redraw

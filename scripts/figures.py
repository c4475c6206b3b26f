"""Refresh the machine-dependent figures quoted in README.md and docs/ from one run here.

One run on one machine, named in the output: the demo's wall time and its
comparison / PCR report images, a 30-cycle ``thermo-casadi run``'s wall
time, every ``scripts/bench_*.py`` (their printed comparisons, verbatim),
the real-time loop's lateness idle and loaded (``bench_board.py`` section 4),
the GUI screenshot (through the GUI's own ``--screenshot``, under Xvfb) and
``scripts/control_figures.py``'s figures. It rewrites:

* ``README.md``: the spans between ``<!-- figure:KEY -->`` and ``<!-- /figure -->``;
* ``docs/benchmarks.md``: the block between ``<!-- figures:run -->`` and
  ``<!-- /figures:run -->`` (the machine, then each script's output);
* ``docs/img/figures.json``: every figure and the machine, for other pages;
* ``docs/img/fig10_12_compare.png``, ``short_pcr_report.png``, ``gui.png`` and
  the control figures.

Takes ~10 minutes on a 2-core machine; ``--skip NAME`` leaves a step out
(its old figures stay). Look at the PNGs afterwards.

    python scripts/figures.py [--skip gui] [--skip bench_mpc] ...
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
IMG = REPO / "docs" / "img"
PY = sys.executable

#: Benchmarks run in this order, with their arguments (defaults unless a shorter run says as much).
BENCHES: list[tuple[str, list[str]]] = [
    ("bench_simulate", []),
    ("bench_control", []),
    ("bench_identify", []),
    ("bench_board", ["--json", "{tmp}/bench_board.json"]),
    ("bench_pcr", []),
    ("bench_mpc", []),
]


def machine() -> dict:
    """What this run ran on (also the load, since the machine may be shared)."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True)
    import casadi
    import numpy

    return {
        "host": platform.node(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "numpy": numpy.__version__,
        "commit": commit.stdout.strip() or "unknown",
        "started_utc": _now(),
        "load_at_start": os.getloadavg(),
    }


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def timed(
    argv: list[str], env: dict | None = None, timeout: float = 900, check: bool = True
) -> tuple[float, str, int]:
    """Run a command from the repository root: wall seconds, stdout, exit status.

    With ``check`` a failure raises with the end of stderr; benchmarks exit 1
    when a floor is missed, which is a figure to report, not a failure.
    """
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=env)
    wall = time.perf_counter() - t0
    if check and proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    return wall, proc.stdout, proc.returncode


def step_demo(tmp: Path, figures: dict) -> None:
    wall, out, _ = timed([PY, "-m", "thermo_casadi", "demo", "--out", str(tmp / "demo")])
    figures["demo_s"] = wall
    shutil.copy(tmp / "demo" / "06_compare" / "compare.png", IMG / "fig10_12_compare.png")
    shutil.copy(tmp / "demo" / "05_runs" / "short_pcr" / "report.png", IMG / "short_pcr_report.png")
    figures["demo_summary"] = out.split("== thermo_casadi demo: summary ==", 1)[-1].strip()


def step_run30(tmp: Path, figures: dict) -> None:
    wall, out, _ = timed([PY, "-m", "thermo_casadi", "run", "standard_3step", "--out", str(tmp / "run30")])
    figures["run30_s"] = wall
    m = re.search(r"(\d+) samples, ([\d.]+) s", out)
    if m:
        figures["run30_samples"], figures["run30_program_s"] = int(m.group(1)), float(m.group(2))


def step_benches(tmp: Path, figures: dict, skip: set[str]) -> None:
    outputs = figures.setdefault("bench_output", {})
    for name, args in BENCHES:
        if name in skip:
            continue
        argv = [PY, str(REPO / "scripts" / f"{name}.py"), *[a.format(tmp=tmp) for a in args]]
        wall, out, status = timed(argv, check=False)
        outputs[name] = {"wall_s": wall, "output": out.rstrip(), "exit": status, "at": _now()}
        save(figures)
        print(f"  {name}: done in {wall:.0f} s (exit {status})", flush=True)
    board = tmp / "bench_board.json"
    if board.exists():
        figures["run_loop_lateness_ms"] = json.loads(board.read_text())["run_loop_lateness_ms"]


def step_gui(tmp: Path, figures: dict) -> None:
    if shutil.which("Xvfb") is None:
        raise RuntimeError("Xvfb not installed")
    display = f":{90 + os.getpid() % 50}"
    xvfb = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1400x900x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(1.0)
        argv = [PY, "-m", "thermo_casadi", "gui", "--program", "paper_fig10", "--autostart"]
        argv += ["--screenshot", str(IMG / "gui.png"), "--screenshot-after", "12", "--quit-after", "12.5"]
        argv += ["--no-dialogs", "--out", str(tmp / "gui")]
        timed(argv, env={**os.environ, "DISPLAY": display})
    finally:
        xvfb.terminate()
        xvfb.wait(5)


def step_control(tmp: Path, figures: dict) -> None:
    timed([PY, str(REPO / "scripts" / "control_figures.py"), "--out", str(IMG)])


def replace_between(text: str, start: str, end: str, new: str) -> str:
    """Replace what lies between the markers ``start`` and ``end`` (both kept); error if missing."""
    i = text.find(start)
    j = text.find(end, i + len(start)) if i >= 0 else -1
    if i < 0 or j < 0:
        raise RuntimeError(f"markers {start!r} ... {end!r} not found")
    return text[: i + len(start)] + new + text[j:]


def rewrite_readme(figures: dict) -> None:
    path = REPO / "README.md"
    text = path.read_text(encoding="utf-8")
    m = figures["machine"]
    where = f"{m['cores']}-core {m['host']} at load {m['load_at_start'][0]:.0f}"
    spans = {
        "demo_s": f"about {figures['demo_s']:.0f} s on a {where}" if "demo_s" in figures else None,
        "run30_s": f"~{figures['run30_s']:.0f} s ({where})" if "run30_s" in figures else None,
    }
    for key, value in spans.items():
        if value is not None:
            text = replace_between(text, f"<!-- figure:{key} -->", "<!-- /figure -->", value)
    path.write_text(text, encoding="utf-8")


def rewrite_benchmarks(figures: dict) -> None:
    m = figures["machine"]
    lines = [
        "",
        f"Measured by `python scripts/figures.py` on {m['host']} ({m['cpu']}, {m['cores']} cores, "
        f"{m['os']}; Python {m['python']}, CasADi {m['casadi']}; commit {m['commit']}) at "
        f"{m['started_utc']}, load average {m['load_at_start'][0]:.1f} at the start and "
        f"{m['load_at_end'][0]:.1f} at the end (a shared machine: timings are noisy). A step left out "
        "with `--skip` keeps the figures of an earlier run (their times are in `docs/img/figures.json`).",
        "",
    ]
    if "demo_s" in figures:
        lines.append(f"- `thermo-casadi demo`: {figures['demo_s']:.0f} s wall")
    if "run30_s" in figures:
        lines.append(
            f"- `thermo-casadi run standard_3step` (30 cycles, lock-step board, compiled controller): "
            f"{figures['run30_s']:.0f} s wall for {figures.get('run30_program_s', math.nan):.0f} s of program"
        )
    late = figures.get("run_loop_lateness_ms")
    if late:
        label = {"idle": "no load added (the machine's own)", "loaded": "every core loaded by the bench"}
        for key in ("idle_realtime", "idle_baseline", "loaded_realtime", "loaded_baseline"):
            r, (load, kind) = late[key], key.split("_")
            measures = "real-time measures" if kind == "realtime" else "baseline: measures off"
            lines.append(
                f"- run-loop lateness, {label[load]}, {measures}: "
                f"p50 {r['p50']:.3f} ms, "
                f"p99 {r['p99']:.3f} ms, max {r['max']:.3f} ms "
                f"({r['over_2ms']} of {r['samples']} samples > 2 ms)"
            )
    for name, res in figures.get("bench_output", {}).items():
        missed = ", a floor missed: exit 1" if res.get("exit") else ""
        at = f", {res['at']}" if res.get("at") else ""
        lines += [
            "",
            f"`python scripts/{name}.py` ({res['wall_s']:.0f} s{missed}{at}):",
            "",
            "```text",
            res["output"],
            "```",
        ]
    lines.append("")
    path = REPO / "docs" / "benchmarks.md"
    text = path.read_text(encoding="utf-8")
    path.write_text(replace_between(text, "<!-- figures:run -->", "<!-- /figures:run -->", "\n".join(lines)))


def save(figures: dict) -> dict:
    """Merge this run's figures into docs/img/figures.json (after every step: a crash keeps them)."""
    figures["machine"]["load_at_end"] = os.getloadavg()
    path = IMG / "figures.json"
    merged = json.loads(path.read_text()) if path.exists() else {}
    merged.update(figures)
    path.write_text(json.dumps(merged, indent=1, default=str) + "\n", encoding="utf-8")
    return merged


STEPS = {"demo": step_demo, "run30": step_run30, "gui": step_gui, "control": step_control}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    choices = [*STEPS, *(name for name, _ in BENCHES)]
    parser.add_argument("--skip", action="append", default=[], choices=choices, help="leave a step out")
    parser.add_argument(
        "--rewrite-only", action="store_true", help="only rewrite README / docs from docs/img/figures.json"
    )
    args = parser.parse_args()
    if args.rewrite_only:
        saved = json.loads((IMG / "figures.json").read_text())
        rewrite_readme(saved)
        rewrite_benchmarks(saved)
        return
    skip = set(args.skip)
    figures: dict = {"machine": machine()}
    print(
        f"figures on {figures['machine']['host']} ({figures['machine']['cpu']}, "
        f"{figures['machine']['cores']} cores)"
    )
    tmp = Path(tempfile.mkdtemp(prefix="figures_"))
    try:
        for name, step in STEPS.items():
            if name not in skip:
                t0 = time.perf_counter()
                step(tmp, figures)
                save(figures)
                print(f"  {name}: done in {time.perf_counter() - t0:.0f} s", flush=True)
        step_benches(tmp, figures, skip)
        print("  benchmarks: done", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    merged = save(figures)
    rewrite_readme(merged)  # a skipped step keeps its figures from the last run
    rewrite_benchmarks(merged)
    print(
        "wrote README.md, docs/benchmarks.md, docs/img/figures.json and the PNGs in docs/img/: look at them"
    )


if __name__ == "__main__":
    main()

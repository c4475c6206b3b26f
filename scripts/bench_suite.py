"""Benchmark: how long the test suite takes, the quick part and all of it, on this machine.

Runs, from the repository root, the part you run while working
(``python -m pytest -q -m "not slow"``) and the whole suite (the README's
``python -m pytest -q``, what ``.ci/run`` runs), each with the pyproject's
xdist settings, and prints for each the wall time, the CPU time of pytest and
its workers (user + system), the test count, and the ratio to the 60 s target
of issue 14. The machine is named: cores, load average before and after (a
shared machine's load makes every figure longer; say so next to a figure).

    python scripts/bench_suite.py [--only quick|all] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 60.0
PARTS = {
    "quick": ["-m", "not slow"],
    "all": [],
}


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_part(extra: list[str]) -> dict[str, object]:
    """One pytest run: wall and CPU time, the summary line."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *extra]
    path = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": path}  # this checkout's package, also under an editable install
    load_before = os.getloadavg()[0]
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    summary = next((line for line in reversed(proc.stdout.splitlines()) if " in " in line), "")
    passed = re.search(r"(\d+) passed", summary)
    # -rf: one "FAILED tests/x.py::test - reason" line per failure, so a red run says which
    failed = [
        line.split(" - ")[0].removeprefix("FAILED ")
        for line in proc.stdout.splitlines()
        if line.startswith("FAILED ")
    ]
    return {
        "command": " ".join(["python", "-m", "pytest", "-q", *extra]),
        "exit": proc.returncode,
        "summary": summary.strip("= "),
        "passed": int(passed.group(1)) if passed else 0,
        "failed_tests": failed,
        "wall_s": wall,
        "cpu_s": cpu,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=sorted(PARTS), help="run one part only")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0]
    print(f"{platform.node()}: {cores} cores, Python {platform.python_version()}, load {load:.2f}")
    results = {}
    for name, extra in PARTS.items():
        if args.only and name != args.only:
            continue
        r = results[name] = run_part(extra)
        print(
            f"  {name:5s} {r['command']:42s} {r['wall_s']:6.1f} s wall ({r['wall_s'] / TARGET_S:.2f}x the "
            f"{TARGET_S:.0f} s target), {r['cpu_s']:6.1f} s CPU, {r['passed']} passed, exit {r['exit']}, "
            f"load {r['load_before']:.1f} -> {r['load_after']:.1f}"
        )
        for test in r["failed_tests"]:  # type: ignore[union-attr]
            print(f"    FAILED {test}")
    if args.json:
        text = json.dumps({"cores": cores, "parts": results}, indent=2)
        args.json.write_text(text + "\n", encoding="utf-8")
    sys.exit(max((int(r["exit"]) for r in results.values()), default=0))


if __name__ == "__main__":
    main()

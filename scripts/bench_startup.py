"""Benchmark: how long ``thermo-casadi --help`` and ``COMMAND --help`` take to start.

Each case runs in a fresh interpreter ``--repeat`` times (the median is
printed). The baselines, measured in the same run: a bare interpreter
(``python -c pass``, the floor) and an interpreter that imports what the
CLI used to load for ``--help`` (casadi, numpy, matplotlib, yaml, serial).
Also prints the cumulative import time of ``thermo_casadi.cli`` from
``python -X importtime``. Give ``--tree DIR`` to measure another checkout
(e.g. an older commit unpacked with ``git archive``) against the same baselines.

    python scripts/bench_startup.py [--repeat 5] [--tree DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = "import casadi, numpy, matplotlib.pyplot, yaml, serial"


def wall(argv: list[str], env: dict[str, str], repeat: int) -> float:
    """Median wall time in s of ``python argv`` over ``repeat`` fresh interpreters."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, *argv], env=env, cwd=env["PYTHONPATH"], capture_output=True, check=True
        )
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def cli_import_s(env: dict[str, str], args: list[str]) -> float:
    """Cumulative import time of ``thermo_casadi.cli`` (``-X importtime``), in s."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "thermo_casadi", *args],
        env=env,
        cwd=env["PYTHONPATH"],  # -m puts the working directory first on sys.path
        capture_output=True,
        text=True,
    )
    for line in proc.stderr.splitlines():
        parts = [p.strip() for p in line.split("|")]
        if len(parts) == 3 and parts[2] == "thermo_casadi.cli":
            return int(parts[1]) / 1e6
    raise RuntimeError("no thermo_casadi.cli line in -X importtime output")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--tree", type=Path, default=REPO, help="checkout to measure (default: this one)")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": str(args.tree.resolve())}
    floor = wall(["-c", "pass"], env, args.repeat)
    heavy = wall(["-c", HEAVY], env, args.repeat)
    print(f"tree {args.tree}  (median of {args.repeat}; 2-core VM shared with other work: noisy)")
    print(f"  python -c pass                      {floor:6.3f} s   (floor)")
    print(f"  python -c '{HEAVY}'  {heavy:6.3f} s   (what --help used to load)")
    for case in (["--help"], ["run", "--help"], ["identify", "--help"], ["gui", "--help"]):
        t = wall(["-m", "thermo_casadi", *case], env, args.repeat)
        imp = cli_import_s(env, case)
        print(
            f"  thermo-casadi {' '.join(case):16s}  {t:6.3f} s   {t / floor:5.2f}x the floor, "
            f"{t / heavy:5.2f}x the heavy imports; thermo_casadi.cli imports in {imp:.3f} s"
        )


if __name__ == "__main__":
    main()

"""Benchmark: a 30-cycle standard PCR program on the lock-step simulated board.

Runs configs/pcr/standard_3step.yaml through the pseudo-terminal, the real
driver and protocol and the compiled default controller, and prints the wall
time, the simulated (program) time and the speed-up over real time. The
baseline is real time itself: the same run with --clock realtime would take the
simulated time.

    python scripts/bench_pcr.py [--program configs/pcr/standard_3step.yaml]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from thermo_casadi.pcr.program import load_program
from thermo_casadi.session import Session

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--program", type=Path, default=REPO / "configs" / "pcr" / "standard_3step.yaml")
    args = parser.parse_args()
    program = load_program(args.program)
    out = Path(tempfile.mkdtemp(prefix="bench_pcr_"))
    with Session.open("sim") as session:
        t0 = time.perf_counter()
        prepared = session.prepare(workdir=out / "codegen")
        t_prep = time.perf_counter() - t0
        t1 = time.perf_counter()
        result = session.run(program, prepared, out_dir=out, final_hold_s=10.0)
        wall = time.perf_counter() - t1
    run = result.metrics["run"]
    simulated = run["total_time_s"]
    print(f"{program.name}: {result.status}, {run['samples']} samples")
    print(f"  controller build + C compile : {t_prep:8.2f} s (once)")
    print(f"  run wall time                : {wall:8.2f} s  (incl. metrics and report)")
    print(f"  simulated (real) time        : {simulated:8.1f} s")
    print(f"  speed-up over real time      : {simulated / wall:8.1f} x")
    print(f"  samples per second           : {run['samples'] / wall:8.0f}")
    print(
        f"  loop overhead per sample     : p50 {run['overhead_us']['p50']:.1f} us, "
        f"p99 {run['overhead_us']['p99']:.1f} us (excluding the serial exchange)"
    )
    print(
        f"  heating {run['mean_heating_c_per_s']:+.1f} C/s, "
        f"cooling {run['mean_cooling_c_per_s']:+.1f} C/s, "
        f"worst overshoot {run['worst_overshoot_c']:.3f} C, "
        f"worst error 3 s after a step {run['worst_error_after_s_c']:.3f} C"
    )


if __name__ == "__main__":
    main()

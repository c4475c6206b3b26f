"""MPC QP solve-time distribution in a 30-cycle PCR run: CasADi in the loop vs generated C.

Runs ``configs/pcr/standard_3step.yaml`` (30 cycles of 95 / 55 / 72 C) on a
lock-step model board (paper model 4, 0.02 C noise) with the MPC, once per
backend, and prints the distribution of the per-sample QP solve time
(median / p99 / max) with each backend's ratio to the baseline (the CasADi
``daqp`` plugin called from Python), all measured in this run:

* ``casadi:daqp`` -- ``casadi.Function`` around the ``daqp`` conic plugin (default);
* ``c:daqp``      -- the same function generated as C, linked to the wheel's libdaqp, via ctypes;
* ``c:qrqp``      -- only with ``--with-qrqp``: generated C with CasADi's own ``qrqp``
  inline (no external library), and ``casadi:qrqp`` from Python; qrqp fails on
  some of these QPs and then iterates long (see docs/optimal.md), ~3 min.

The floor of issue 8 is p99 < 10 ms (the sample time is 55 ms).

    python scripts/bench_mpc.py [--cycles 30] [--with-qrqp]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from thermo_casadi.model import paper_model
from thermo_casadi.mpc import MpcController, MpcSettings
from thermo_casadi.pcr.evaluate import ModelPlantBoard
from thermo_casadi.pcr.mpc_run import run_mpc_program
from thermo_casadi.pcr.program import load_program, program_from_dict, program_to_dict
from thermo_casadi.pcr.runner import RunSettings

REPO = Path(__file__).resolve().parents[1]


def program_with_cycles(cycles: int):
    data = program_to_dict(load_program(REPO / "configs" / "pcr" / "standard_3step.yaml"))
    for stage in data["stages"]:
        if stage.get("cycles", 1) > 1:
            stage["cycles"] = cycles
    return program_from_dict(data)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=30, help="PCR cycles (30)")
    parser.add_argument("--with-qrqp", action="store_true", help="also time qrqp (generated C and Python)")
    args = parser.parse_args()
    program = program_with_cycles(args.cycles)
    model = paper_model(4)
    backends = [("daqp", False), ("daqp", True)]
    if args.with_qrqp:
        backends += [("qrqp", True), ("qrqp", False)]
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        print("no C compiler: only the CasADi backends are timed")
        backends = [b for b in backends if not b[1]]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for solver, codegen in backends:
            t0 = time.perf_counter()
            ctrl = MpcController(
                model, MpcSettings(solver=solver, codegen=codegen), codegen_dir=Path(tmp) / f"cg_{solver}"
            )
            build_s = time.perf_counter() - t0
            board = ModelPlantBoard(model, noise_c=0.02, seed=0)
            t1 = time.perf_counter()
            res = run_mpc_program(program, board, ctrl, Path(tmp) / f"run_{solver}_{codegen}", RunSettings())
            wall = time.perf_counter() - t1
            st = res.metrics["controller"]
            rows.append((st, build_s, wall, res.loop.samples, res.status))
            ctrl.close()
    base = rows[0][0]
    print(f"30-cycle style run: {program.name}, {args.cycles} cycles, {rows[0][3]} samples per run\n")
    print(f"{'backend':>13}  {'median ms':>9}  {'p99 ms':>7}  {'max ms':>7}  {'x median':>8}  {'x p99':>6}  "
          f"{'fails':>5}  {'build s':>7}  {'run s':>6}  status")  # fmt: skip
    for st, build_s, wall, _, status in rows:
        print(
            f"{st['backend']:>13}  {st['median_ms']:9.3f}  {st['p99_ms']:7.3f}  {st['max_ms']:7.2f}  "
            f"{base['median_ms'] / st['median_ms']:8.2f}  {base['p99_ms'] / st['p99_ms']:6.2f}  "
            f"{st['failures']:5d}  {build_s:7.2f}  {wall:6.1f}  {status}"
        )
    print("\n(x = speed-up over casadi:daqp in this run; floor: p99 < 10 ms)")


if __name__ == "__main__":
    main()

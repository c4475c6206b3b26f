"""Benchmark: the in-process batch simulation vs the pty lock-step path, and Dask scaling.

Everything in one run on the same machine:

1. baseline: the paper's Fig. 10 program with the default controller through
   the pty lock-step path (the loop, the driver, the protocol, the simulated
   board on a pseudo-terminal, the compiled C law): plant-samples per second
   of the loop alone (controller compile, metrics and report not counted),
   the faster of two runs;
2. the batch path in this process (one core): ``--chips`` chips of the
   issue's batch (+-10 % time scale, +-8 % gain, +-2 C ambient) through
   :func:`thermo_casadi.robustness.batch.simulate_batch`: the compiled loop
   (:mod:`thermo_casadi.robustness.compiled`; first call: library load from
   the per-user cache; then the median of 3 calls keeping the figures'
   columns, as a study does, with the chips' Python set-up timed alone; then
   every log column, on at most 2,000 chips), then the numpy loop (at most
   1,000 chips): chip-samples per second and the ratios to the baseline and
   between the two;
3. the whole study (``thermo-casadi robustness`` minus the plot: chips made
   from their draws on the workers, judged, streamed to ``samples.jsonl``):
   ``--dask-chips`` chips (20,000) x Fig. 10 with 1 and with 2 workers, on a
   Dask LocalCluster and on a real cluster (``dask scheduler`` plus ``dask
   worker`` processes started as from a shell, used through ``--scheduler``),
   cluster start-up included: the wall times and the 1 -> 2 worker scaling.

    python scripts/bench_robustness.py [--chips 1000] [--skip-dask] [--dask-chips 20000] [--only-dask]

Timings on a shared machine are noisy: compare the ratios, which are measured
in the same run.
"""

# ruff: noqa: E402 (the thread pools are pinned before the imports that load numpy)
from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import tempfile
import time
from pathlib import Path

# "1 core" means one: BLAS / OpenMP thread pools pinned before numpy is imported (as on the workers)
for _pool in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_pool, "1")

import numpy as np

from thermo_casadi.pcr.program import load_program
from thermo_casadi.robustness.batch import FIGURE_COLUMNS, _Board, simulate_batch
from thermo_casadi.robustness.controller import build_from_recipe, resolve_controller
from thermo_casadi.robustness.evaluate import Spec
from thermo_casadi.robustness.execute import Execution
from thermo_casadi.robustness.spread import batch_from_spread, draws_from_spread, load_spread
from thermo_casadi.robustness.study import StudySettings, run_study
from thermo_casadi.session import Session

REPO = Path(__file__).resolve().parents[1]


def pty_baseline(program, out: Path, runs: int = 2) -> float:
    """Chip-samples per second of the lock-step loop over the pty (one chip; the fastest of ``runs``)."""
    rates = []
    with Session.open("sim") as session:
        prepared = session.prepare("default", workdir=out / "codegen")
        for i in range(runs):
            result = session.run(program, prepared, out_dir=out / f"pty{i}", report_limits=False)
            loop_s = result.loop.timing["wall_s"]
            print(f"pty lock-step path: {result.loop.samples} chip-samples in {loop_s:.2f} s (loop only)")
            rates.append(result.loop.samples / loop_s)
    return max(rates)  # the baseline at its best: the ratios are not flattered by a slow pty run


def timed_batch(law, chips, program, engine: str, columns=None, calls: int = 1) -> tuple[float, int]:
    """Wall time (the median of ``calls``) and chip-samples of a :func:`simulate_batch` call on ``engine``.

    For the compiled loop, also prints the share of chip-samples its vectorised lane path ran.
    """
    walls, result = [], None
    for _ in range(calls):
        result = None  # one batch's logs alive at a time
        t0 = time.perf_counter()
        result = simulate_batch(law, chips, program, engine=engine, columns=columns)
        walls.append(time.perf_counter() - t0)
    if result.lane_rows is not None:
        print(f"  (lane path: {result.lane_rows.sum() / max(1, result.rows.sum()):.1%} of the chip-samples)")
    return statistics.median(walls), int(result.rows.sum())


def time_split(law, chips, program) -> None:
    """Print where a compiled batch's CPU time goes: the chips' set-up, the seeding, the C loop, the rest.

    The set-up, the seeding and the C loop's calls are wrapped in ``time.process_time`` for one call (the
    median of 3 by total CPU time), then put back. The C loop draws the noise itself; its share is
    measured alone after (``tcb_noise``: the same generators, the same number of samples).
    """
    from thermo_casadi.robustness import batch, compiled

    lib = compiled.load_library(compiled.batch_library(law))
    spent: dict[str, float] = {}

    def timed(name, fn):
        def call(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] = spent.get(name, 0.0) + time.process_time() - t0

        return call

    parts = {
        "the chips' set-up in Python (exact ZOH per chip, films, supply)": (batch._Board, "__init__"),
        "the noise generators' seeding (C)": (compiled, "mt_states"),
        "the C loop (the noise's draws included)": (lib, "tcb_run"),
    }
    saved = {name: getattr(obj, attr) for name, (obj, attr) in parts.items()}
    runs = []
    try:
        for name, (obj, attr) in parts.items():
            setattr(obj, attr, timed(name, saved[name]))
        for _ in range(3):
            spent.clear()
            t0 = time.process_time()
            result = simulate_batch(law, chips, program, engine="compiled", columns=FIGURE_COLUMNS)
            runs.append((time.process_time() - t0, dict(spent)))
    finally:
        for name, (obj, attr) in parts.items():
            setattr(obj, attr, saved[name])
    total, split = sorted(runs, key=lambda r: r[0])[1]
    n = int(result.rows.sum())
    print(f"  where the CPU time goes ({n / total:,.0f} chip-samples per CPU-second, the median of 3 calls):")
    for name, seconds in [
        *split.items(),
        ("the rest (Python set-up, the logs' allocation)", total - sum(split.values())),
    ]:
        print(f"    {name}: {100 * seconds / total:.0f} %, {1e9 * seconds / n:.0f} ns a chip-sample")
    states = compiled.mt_states(lib, [c.seed for c in chips])
    which = np.arange(len(chips), dtype=np.int64)
    std = np.full(len(chips), 0.02)
    out = np.empty((len(chips), compiled.SEGMENT))
    blocks = -(-n // (len(chips) * compiled.SEGMENT))  # as many samples as the batch drew, or a few more
    t0 = time.process_time()
    for _ in range(blocks):
        lib.tcb_noise(len(chips), which, which, states, compiled.SEGMENT, std, out)
    drawn = blocks * len(chips) * compiled.SEGMENT
    alone = 1e9 * (time.process_time() - t0) / drawn
    print(f"    of the C loop, the noise alone (tcb_noise, the same draws): {alone:.1f} ns a sample")


def report_rate(label: str, chips: int, samples: int, wall: float) -> float:
    """Print one path's figure; its chip-samples per second."""
    rate = samples / wall
    print(f"{label}: {chips} chips, {samples} chip-samples in {wall:.2f} s = {rate:,.0f} chip-samples/s")
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chips", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--skip-dask", action="store_true", help="only the single-core comparison")
    parser.add_argument("--dask-chips", type=int, default=20_000, help="chips of section 3 (20,000)")
    parser.add_argument("--only-dask", action="store_true", help="only section 3 (the Dask scaling)")
    args = parser.parse_args()
    program = load_program(REPO / "configs" / "pcr" / "paper_fig10.yaml")
    spread = load_spread(REPO / "configs" / "robustness" / "paper_batch.yaml")
    batch = batch_from_spread(spread, args.chips, args.seed)
    out = Path(tempfile.mkdtemp(prefix="bench_robustness_"))
    print(f"machine: {os.cpu_count()} cores (shared: compare the ratios), load {os.getloadavg()[0]:.1f}")
    if args.only_dask:
        dask_scaling(resolve_controller("default"), program, spread, args.dask_chips, args.seed, out)
        return

    base = pty_baseline(program, out)
    recipe = resolve_controller("default")
    law = build_from_recipe(recipe)
    chips = batch.chips
    wall, samples = timed_batch(law, chips, program, "compiled", FIGURE_COLUMNS)
    first = report_rate("compiled batch path, 1 core, first call (library load)", len(chips), samples, wall)
    wall, samples = timed_batch(law, chips, program, "compiled", FIGURE_COLUMNS, calls=3)
    fast = report_rate(
        "compiled batch path, 1 core, the figures' columns (t_s, target_c, temperature_c, voltage_v: "
        "what a study keeps; median of 3 calls)",
        len(chips),
        samples,
        wall,
    )
    t0 = time.perf_counter()
    _Board(chips)
    setup = time.perf_counter() - t0
    print(
        f"  of which the chips' set-up in Python (exact ZOH per chip, films, supply): {setup:.2f} s; "
        f"the rest (seeding and noise, the C loop, the logs): {samples / max(wall - setup, 1e-9):,.0f} "
        "chip-samples/s"
    )
    time_split(law, chips, program)
    some = chips[: min(len(chips), 2000)]  # every column of 20,000 chips would be 2 GB of logs
    wall, samples = timed_batch(law, some, program, "compiled", None, calls=3)
    full = report_rate(
        "compiled batch path, 1 core, all 13 log columns (median of 3)", len(some), samples, wall
    )
    some = chips[: min(len(chips), 1000)]
    wall, samples = timed_batch(law, some, program, "numpy")
    numpy_rate = report_rate("numpy batch path, 1 core, all 13 log columns", len(some), samples, wall)
    print(f"pty path: {base:,.0f} chip-samples/s")
    print(
        f"RATIO batch / pty per core: {fast / base:,.0f}x (the figures' columns), {full / base:,.0f}x "
        f"(all columns), {first / base:,.0f}x (first call); numpy batch / pty: {numpy_rate / base:,.0f}x; "
        f"compiled / numpy batch: {full / numpy_rate:.1f}x; target >= 10,000x"
    )
    if args.skip_dask:
        return
    dask_scaling(recipe, program, spread, args.dask_chips, args.seed, out)


def dask_scaling(recipe, program, spread, chips: int, seed: int, out: Path) -> None:
    """Section 3: the study on 1 and 2 workers, LocalCluster and shell-started cluster, start-up included."""
    from thermo_casadi.robustness.shell_cluster import shell_cluster

    draws = draws_from_spread(spread, chips, seed)
    settings = StudySettings(spec=Spec(), plots=False)
    walls: dict[tuple[str, int], float] = {}
    for kind in ("LocalCluster", "dask scheduler + dask worker processes"):
        for workers in (1, 2):
            folder = out / f"study_{kind[:5]}_{workers}"
            t0 = time.perf_counter()
            with contextlib.ExitStack() as stack:
                if kind == "LocalCluster":
                    execution = Execution("dask", workers=workers)
                else:
                    address = stack.enter_context(shell_cluster(workers, folder / "cluster"))
                    execution = Execution("dask", scheduler=address, workers=workers)
                run_study(
                    recipe,
                    program,
                    draws,
                    folder,
                    settings,
                    seed=seed,
                    log=lambda _m: None,
                    execution=execution,
                )
            walls[kind, workers] = wall = time.perf_counter() - t0
            print(
                f"study on {kind}, {workers} worker(s): {chips} chips x {program.name} in {wall:.1f} s "
                f"(cluster start and stop included; {execution.chunks} chunks, "
                f"{1e3 * execution.per_chip_s:.2f} ms a chip on a worker; "
                f"threads {execution.threads.split(' (')[0]}; "
                f"loop shipped: {execution.shipped}); load {os.getloadavg()[0]:.1f}"
            )
        print(
            f"SCALING 1 -> 2 workers on {kind}: {walls[kind, 1] / walls[kind, 2]:.2f}x "
            f"({walls[kind, 1]:.1f} s -> {walls[kind, 2]:.1f} s at {chips} chips; target >= 1.8x)"
        )


if __name__ == "__main__":
    main()

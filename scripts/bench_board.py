"""Benchmark: the board's round trip, closed-loop throughput and real-time jitter.

1. "Set DAC then read ADC" round trips through the full driver over a pseudo-terminal
   to the lock-step simulated board (median, p99), against a baseline in the same run:
   the same frame bytes echoed by a bare pty thread to a bare pyserial client (the
   floor set by the pty, the GIL and pyserial; ratio ours / floor).
2. Closed-loop samples per second through the full driver (PI on v^2, lock-step).
3. Jitter of a 55 ms real-time loop on the real-time board: lateness of each exchange
   against its deadline with our Ticker; baselines in the same run: the same Ticker with
   no I/O at all (what the machine's scheduler allows) and a naive ``time.sleep(dt)`` loop.

4. The run loop under load (issue 14): lateness of each sample of ``thermo-casadi run``'s
   loop (a 55 C hold on the real-time simulated board) with its real-time measures
   (SCHED_FIFO, mlockall, GC between samples, short GIL switch interval; the simulated
   board's thread at FIFO too), idle and with every core saturated by busy-loop processes
   this script starts itself; baseline in the same run: the same loop with every measure
   off (``RealtimeSettings.off()``, an ordinary board thread), idle and loaded.

Floors (issue 3): round trip median < 1 ms; >= 500 closed-loop samples/s; jitter p99 < 2 ms;
(issue 14): run-loop lateness p99 < 2 ms with every core loaded.

    python scripts/bench_board.py [--samples 5000] [--jitter-s 20] [--loop-s 20] [--json out/bench_board.json]
    python scripts/bench_board.py --only-load [--loop-s 20]     # section 4 alone
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tty
from pathlib import Path

import numpy as np
import serial

from thermo_casadi.board import open_board, simulated
from thermo_casadi.board.protocol import Exchange, encode
from thermo_casadi.experiment.runner import Ticker, _pi_step
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.pcr.runlog import control_samples, read_run_log
from thermo_casadi.runtime import realtime
from thermo_casadi.serialize import write_json
from thermo_casadi.session import Session


def pct(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x), q))


def bench_round_trip(n: int) -> list[float]:
    times = []
    with open_board("sim") as board:
        for k in range(200):  # warm up
            board.exchange(1.0 + (k % 7) * 0.1)
        for k in range(n):
            t0 = time.perf_counter()
            board.exchange(2.0 + (k % 11) * 0.1)
            times.append(time.perf_counter() - t0)
    return times


def bench_echo_floor(n: int) -> list[float]:
    """Bare pty echo thread + bare pyserial client, same bytes per round trip."""
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            r, _, _ = select.select([master], [], [], 0.05)
            if r:
                os.write(master, os.read(master, 4096))

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    port = serial.serial_for_url(os.ttyname(slave), timeout=0.5)
    frame = encode(Exchange(2457), 1)
    frame = frame + frame[:7]  # reply frames are 7 bytes longer than the request (11-byte payload)
    times = []
    for _ in range(n + 200):
        t0 = time.perf_counter()
        port.write(frame)
        got = b""
        while len(got) < len(frame):
            got += port.read(max(1, port.in_waiting))
        times.append(time.perf_counter() - t0)
    stop.set()
    th.join()
    port.close()
    os.close(master)
    os.close(slave)
    return times[200:]


def bench_closed_loop(n: int) -> tuple[float, float]:
    with open_board("sim") as board:
        v, integral, dt = 0.0, 0.0, board.info.sample_period_s
        t0 = time.perf_counter()
        for k in range(n):
            r = board.exchange(v)
            sp = 55.0 if (k // 400) % 2 == 0 else 95.0
            v, integral = _pi_step(0.2, 0.4, integral, sp - r.temperature_c, dt, 3.5**2, 0.0)
        elapsed = time.perf_counter() - t0
    return n / elapsed, r.temperature_c


def bench_empty_ticker(duration_s: float) -> list[float]:
    dt = 0.055
    ticker = Ticker(dt)
    return [ticker.wait(k) for k in range(round(duration_s / dt))]


def bench_jitter(duration_s: float, naive: bool) -> list[float]:
    dt = 0.055
    n = round(duration_s / dt)
    late = []
    with open_board("sim", clock="realtime") as board:
        if naive:
            t0 = time.monotonic()
            for k in range(n):
                late.append(time.monotonic() - (t0 + k * dt))
                board.exchange(2.0)
                time.sleep(dt)
        else:
            ticker = Ticker(dt)
            for k in range(n):
                late.append(ticker.wait(k))
                board.exchange(2.0)
    return late


class CpuLoad:
    """``n`` busy-loop processes (ordinary priority) for the length of a ``with`` block."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> CpuLoad:
        spin = [sys.executable, "-c", "while True: pass"]
        self.procs = [subprocess.Popen(spin) for _ in range(self.n)]
        time.sleep(1.0)  # let them start spinning
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            p.wait(5)


def bench_run_loop(seconds: float, measures: bool, prepared, workdir: Path) -> dict:
    """Lateness (ms) of every sample of the run loop holding 55 C on the real-time simulated board."""
    program = program_from_dict(
        {
            "name": "hold",
            "stages": [{"name": "hold", "steps": [{"name": "55", "temperature_c": 55, "hold_s": 0}]}],
        }
    )
    saved = (realtime.DEFAULT_SETTINGS, simulated.BOARD_THREAD_PRIORITY)
    if not measures:
        realtime.DEFAULT_SETTINGS, simulated.BOARD_THREAD_PRIORITY = realtime.RealtimeSettings.off(), 0
    try:
        with Session.open("sim", realtime=True) as session:
            result = session.run(
                program, prepared, out_dir=workdir, final_hold_s=seconds, report_limits=False
            )
    finally:
        realtime.DEFAULT_SETTINGS, simulated.BOARD_THREAD_PRIORITY = saved
    # control samples only: the end / heater-off rows that close every log have no deadline
    late = control_samples(read_run_log(workdir / "log.csv"))["late_ms"][1:]  # nor has sample 0
    return {
        "status": result.status,
        "trip": result.loop.trip_reason,
        "overruns": result.loop.timing.get("overruns"),
        "samples": int(late.size),
        "p50": float(np.percentile(late, 50)),
        "p99": float(np.percentile(late, 99)),
        "max": float(late.max()),
        "over_2ms": int((late > 2.0).sum()),
        "granted": result.loop.timing.get("realtime"),
    }


def bench_load(seconds: float) -> dict:
    """Section 4: idle and loaded, with the real-time measures and without, in one run."""
    tmp = Path(tempfile.mkdtemp(prefix="bench_board_"))
    try:
        with Session.open("sim", realtime=True) as session:
            prepared = session.prepare(workdir=tmp / "codegen")
        out: dict = {"cores": os.cpu_count(), "seconds": seconds}
        for load in (False, True):
            with CpuLoad(os.cpu_count() or 1) if load else contextlib.nullcontext():
                for measures in (True, False):
                    key = f"{'loaded' if load else 'idle'}_{'realtime' if measures else 'baseline'}"
                    out[key] = bench_run_loop(seconds, measures, prepared, tmp / key)
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def print_load(res: dict) -> None:
    granted = res["idle_realtime"]["granted"] or {}
    print(
        f"  run loop lateness, {res['seconds']:g} s per case at 55 ms; load = {res['cores']} busy-loop "
        f"processes (every core); granted: {granted.get('priority')}, memory locked "
        f"{granted.get('memory_locked')}, GC between samples {granted.get('manual_gc')}"
    )
    if granted.get("notice"):
        print(f"    {granted['notice']}")
    for key in ("idle_realtime", "idle_baseline", "loaded_realtime", "loaded_baseline"):
        r = res[key]
        print(
            f"    {key:16s} p50 {r['p50']:7.3f} ms   p99 {r['p99']:7.3f} ms   max {r['max']:7.3f} ms   "
            f"> 2 ms: {r['over_2ms']} of {r['samples']}, overruns {r['overruns']}, {r['status']}"
            + (f" ({r['trip']})" if r["trip"] else "")
        )
    for load in ("idle", "loaded"):
        rt, base = res[f"{load}_realtime"], res[f"{load}_baseline"]
        print(f"    {load}: baseline / real-time p99 = {base['p99'] / max(rt['p99'], 1e-9):.1f} x")
    ok = res["loaded_realtime"]["p99"] < 2.0
    print(f"  floor (issue 14) loaded p99 < 2 ms: {'yes' if ok else 'NO'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--jitter-s", type=float, default=20.0)
    parser.add_argument("--loop-s", type=float, default=20.0, help="seconds per run-loop case (section 4)")
    parser.add_argument("--only-load", action="store_true", help="run section 4 only")
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args()
    if args.only_load:
        res = bench_load(args.loop_s)
        print_load(res)
        if args.json:
            write_json(args.json, {"run_loop_lateness_ms": res})
        return

    rt = bench_round_trip(args.samples)
    floor = bench_echo_floor(args.samples)
    rate, t_end = bench_closed_loop(args.samples)
    assert 50.0 < t_end < 100.0, f"closed loop ended at {t_end} C: the PI did not track"  # sanity, not timing
    jit = bench_jitter(args.jitter_s, naive=False)
    empty = bench_empty_ticker(args.jitter_s)
    jit_naive = bench_jitter(min(args.jitter_s, 5.0), naive=True)
    # the naive loop drifts: its "lateness" grows without bound; report its per-tick period error too
    naive_period_err = np.diff(np.asarray(jit_naive))

    med, p99 = pct(rt, 50) * 1e3, pct(rt, 99) * 1e3
    fmed, fp99 = pct(floor, 50) * 1e3, pct(floor, 99) * 1e3
    j50, j99, jmax = pct(jit, 50) * 1e3, pct(jit, 99) * 1e3, max(jit) * 1e3
    e50, e99, emax = pct(empty, 50) * 1e3, pct(empty, 99) * 1e3, max(empty) * 1e3
    n_late = sum(x > 0.002 for x in jit)
    e_late = sum(x > 0.002 for x in empty)
    print(f"board benchmark ({args.samples} samples; jitter over {args.jitter_s:g} s at 55 ms)")
    print("  set-DAC-then-read round trip, full driver over pty, lock-step board:")
    print(f"    median {med:7.3f} ms   p99 {p99:7.3f} ms     (floor: median < 1 ms)")
    print(f"  baseline: bare pty echo + bare pyserial, same bytes: median {fmed:.3f} ms, p99 {fp99:.3f} ms")
    print(f"    ratio ours / bare floor (median)       : {med / fmed:7.2f} x")
    print(f"  closed loop (PI) through the full driver : {rate:7.0f} samples/s  (floor >= 500)")
    print("  real-time 55 ms loop, lateness of each exchange vs its deadline (Ticker):")
    print(f"    median {j50:.3f} ms   p99 {j99:.3f} ms   max {jmax:.3f} ms   (floor: p99 < 2 ms)")
    print(f"    ticks later than 2 ms: {n_late} of {len(jit)}")
    print("  baseline: the same Ticker with no I/O (the machine's own scheduling jitter):")
    print(f"    median {e50:.3f} ms   p99 {e99:.3f} ms   max {emax:.3f} ms", end="")
    print(f"   ticks > 2 ms: {e_late} of {len(empty)}")
    print(
        f"  baseline naive sleep(dt) loop: drifts {jit_naive[-1] * 1e3:.1f} ms in {len(jit_naive)} ticks "
        f"(mean period error {np.mean(naive_period_err) * 1e3:.3f} ms per tick)"
    )
    verdict = {
        "round_trip_median_ok": med < 1.0,
        "closed_loop_rate_ok": rate >= 500,
        "jitter_p99_ok": j99 < 2.0,
    }
    print("  floors met: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in verdict.items()))
    load = bench_load(args.loop_s)
    print_load(load)
    if args.json:
        write_json(
            args.json,
            {
                "round_trip_ms": {"median": med, "p99": p99},
                "bare_floor_ms": {"median": fmed, "p99": fp99},
                "ratio_median": med / fmed,
                "closed_loop_samples_per_s": rate,
                "jitter_ms": {"median": j50, "p99": j99, "max": jmax, "ticks_late_2ms": n_late},
                "empty_ticker_ms": {"median": e50, "p99": e99, "max": emax, "ticks_late_2ms": e_late},
                "naive_drift_ms": jit_naive[-1] * 1e3,
                "run_loop_lateness_ms": load,
                **verdict,
            },
        )


if __name__ == "__main__":
    main()

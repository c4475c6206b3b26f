"""Benchmark: the board's round trip, closed-loop throughput and real-time jitter.

1. "Set DAC then read ADC" round trips through the full driver over a pseudo-terminal
   to the lock-step simulated board (median, p99), against a baseline in the same run:
   the same frame bytes echoed by a bare pty thread to a bare pyserial client (the
   floor set by the pty, the GIL and pyserial; ratio ours / floor).
2. Closed-loop samples per second through the full driver (PI on v^2, lock-step).
3. Jitter of a 55 ms real-time loop on the real-time board: lateness of each exchange
   against its deadline with our Ticker; baselines in the same run: the same Ticker with
   no I/O at all (what the machine's scheduler allows) and a naive ``time.sleep(dt)`` loop.

Floors (issue 3): round trip median < 1 ms; >= 500 closed-loop samples/s; jitter p99 < 2 ms.

    python scripts/bench_board.py [--samples 5000] [--jitter-s 20] [--json out/bench_board.json]
"""

from __future__ import annotations

import argparse
import os
import select
import threading
import time
import tty

import numpy as np
import serial

from thermo_casadi.board import open_board
from thermo_casadi.board.protocol import Exchange, encode
from thermo_casadi.experiment.runner import Ticker, _pi_step
from thermo_casadi.serialize import write_json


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--jitter-s", type=float, default=20.0)
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args()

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
                **verdict,
            },
        )


if __name__ == "__main__":
    main()

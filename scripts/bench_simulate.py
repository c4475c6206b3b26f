"""Benchmark: simulate paper model 4 for 100,000 samples.

Ours (the cached CasADi ``mapaccum`` simulation) against a plain numpy loop
over the same discretised matrices, in one run; prints both times and the
ratio, and checks that both give the same temperatures.

    python scripts/bench_simulate.py [--samples 100000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from thermo_casadi.model import paper_model


def numpy_loop(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, q: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The baseline: one matrix-vector product per sample in Python."""
    x = x0.copy()
    y = np.empty(q.size)
    bd = Bd.ravel()
    c = C.ravel()
    for k in range(q.size):
        y[k] = c @ x
        x = Ad @ x + bd * q[k]
    return y


def best_of(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    model = paper_model(4)
    rng = np.random.default_rng(0)
    v = np.repeat(rng.uniform(0, 3.5, args.samples // 50 + 1), 50)[: args.samples]
    x0 = model.steady_state(v[0])
    Ad, Bd = model.discretise()
    _, _, C = model.state_space()

    t0 = time.perf_counter()
    ours = model.simulate(v, x0=x0).temperature_c  # first call builds and caches the function
    first = time.perf_counter() - t0
    t_ours = best_of(lambda: model.simulate(v, x0=x0), args.repeat)
    base = numpy_loop(Ad, Bd, C, model.q_of_v(v), x0) + model.ambient_c
    t_loop = best_of(lambda: numpy_loop(Ad, Bd, C, model.q_of_v(v), x0), max(1, args.repeat // 2))

    err = float(np.max(np.abs(ours - base)))
    print(f"simulate paper model 4, {args.samples} samples (best of {args.repeat})")
    print(f"  thermo_casadi (casadi mapaccum) : {t_ours * 1e3:9.2f} ms")
    print(f"  (first call, incl. building)    : {first * 1e3:9.2f} ms")
    print(f"  numpy loop over Ad, Bd          : {t_loop * 1e3:9.2f} ms")
    print(f"  ratio loop / ours               : {t_loop / t_ours:9.1f} x")
    print(f"  max |difference|                : {err:.2e} C")


if __name__ == "__main__":
    main()

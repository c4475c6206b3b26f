"""Benchmark: one controller call, three ways, and the ITSE tuning time.

In one run, on the paper's controller (model 4, kc 0.2107, ti 0.2242 s, heater limit 3.5 V,
conditional anti-windup, integral updated before the output):

* the generated C through ctypes (``CtypesLaw``: buffers allocated once);
* the same ``casadi.Function`` called from Python;
* a plain Python implementation of the same law (the baseline; checked to agree);

median per-call times over batches, the ratios, and the wall time of ITSE
tuning (first call incl. building the CasADi functions, and warm), LM and IPOPT.
Floors from the issue: compiled call <= 5 us median, tuning <= 1 s.

    python scripts/bench_control.py [--calls 200000] [--json out/bench_control.json]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

from thermo_casadi.control import Gains, linearizing_pi
from thermo_casadi.control.codegen import build_and_load
from thermo_casadi.control.tuning import TuneOptions, _itse_functions, tune_itse
from thermo_casadi.model import default_model, paper_model
from thermo_casadi.serialize import write_json

FLOOR_CALL_US = 5.0
FLOOR_TUNE_S = 1.0


def plain_python_law(kc: float, ti: float, dt: float, v_max_v: float, p: list[float], iterations: int = 40):
    """The linearizing PI in plain Python (conditional anti-windup, integral before).

    ``m = 2``: the closed-form root; ``m >= 3``: the same safeguarded Newton
    iteration as :func:`thermo_casadi.control.inversion.invert_q`.
    """
    u_max = v_max_v * v_max_v

    def poly(u: float) -> float:
        acc = 0.0
        for c in reversed(p):
            acc = (acc + c) * u
        return u * (1 + acc)

    def dpoly(u: float) -> float:
        acc = 0.0
        for i in range(len(p), 0, -1):
            acc = (acc + (i + 1) * p[i - 1]) * u
        return 1 + acc

    q_max = poly(u_max)
    ki_dt = kc / ti * dt

    def law(r: float, y: float, z: float) -> tuple[float, float]:
        e = r - y
        z_cand = z + ki_dt * e
        demand = kc * e + z_cand
        winding = (demand > q_max and e > 0) or (demand < 0 and e < 0)
        z_next = z if winding else z_cand
        q = min(max(demand, 0.0), q_max)
        u = 2 * q / (1 + math.sqrt(max(1 + 4 * p[0] * q, 0.0)))
        if len(p) > 1:
            lo, hi = 0.0, u_max
            u = min(max(u, 0.0), u_max)
            for _ in range(iterations):
                f = poly(u) - q
                if f <= 0:
                    lo = u
                if f >= 0:
                    hi = u
                step = u - f / max(dpoly(u), 1e-300)
                u = step if lo <= step <= hi else 0.5 * (lo + hi)
        v = min(max(math.sqrt(u), 0.0), v_max_v)
        return v, z_next

    return law


def per_call_us(fn: Callable[[int], None], batch: int, batches: int) -> tuple[float, float]:
    """(median, min) of per-call microseconds over ``batches`` batches of ``batch`` calls."""
    fn(min(batch, 100))  # warm up
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        fn(batch)
        times.append((time.perf_counter() - t0) / batch * 1e6)
    return statistics.median(times), min(times)


def bench_law(model, gains: Gains, calls: int) -> dict:
    """Time the three implementations of one law and check they agree."""
    ctl = linearizing_pi(model, gains, 3.5)
    _, _, p = model.structure.split(model.theta)
    py_law = plain_python_law(gains.kc, gains.ti_s, model.dt_s, 3.5, [float(c) for c in p])
    rng = np.random.default_rng(1)
    r_in = rng.uniform(25, 100, 1024).tolist()
    y_in = rng.uniform(25, 100, 1024).tolist()
    z_in = rng.uniform(0, 12, 1024).tolist()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        compiled, _ = build_and_load(ctl, tmp)
        build_s = time.perf_counter() - t0
        assert compiled is not None
        worst = 0.0  # the three implementations agree: the benchmark compares equal work
        for k in range(1024):
            v_c, z_c, _ = compiled(r_in[k], y_in[k], [z_in[k]])
            v_f, z_f, _ = ctl(r_in[k], y_in[k], [z_in[k]])
            v_p, z_p = py_law(r_in[k], y_in[k], z_in[k])
            worst = max(worst, abs(v_c - v_f), abs(z_c[0] - z_f[0]), abs(v_p - v_f), abs(z_p - z_f[0]))

        def run_compiled(n: int) -> None:
            s = [z_in[0]]
            for k in range(n):
                j = k & 1023
                _, s, _ = compiled(r_in[j], y_in[j], s)

        fn, P = ctl.function, ctl.params

        def run_function(n: int) -> None:
            s = z_in[0]
            for k in range(n):
                j = k & 1023
                _, s, _ = fn(r_in[j], y_in[j], s, P)

        def run_python(n: int) -> None:
            s = z_in[0]
            for k in range(n):
                j = k & 1023
                _, s = py_law(r_in[j], y_in[j], s)

        batch = 1000
        c_med, _ = per_call_us(run_compiled, batch, max(1, calls // batch))
        f_med, _ = per_call_us(run_function, 200, 50)
        p_med, _ = per_call_us(run_python, batch, max(1, calls // batch // 4))
        compiled.close()
    return {
        "model": model.name,
        "m": model.structure.m,
        "compiled_us": c_med,
        "function_us": f_med,
        "python_us": p_med,
        "ratio_function_over_compiled": f_med / c_med,
        "ratio_python_over_compiled": p_med / c_med,
        "max_abs_difference": worst,
        "build_s": build_s,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=200_000, help="calls of the compiled controller")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()

    gains = Gains(0.2107, 0.2242)
    laws = [bench_law(paper_model(4), gains, args.calls), bench_law(paper_model(5), gains, args.calls)]
    model = default_model()
    tuning = {}
    for solver in ("lm", "ipopt"):
        _itse_functions.cache_clear()  # first call builds the CasADi functions
        t0 = time.perf_counter()
        res = tune_itse(model, TuneOptions(solver=solver))
        cold = time.perf_counter() - t0
        tuning[solver] = {"cold_s": cold, "warm_s": _best_warm(model, solver), "kc": res.kc, "ti_s": res.ti_s}

    print("controller call (median of per-call averages over batches of 1000; heater limit 3.5 V)")
    for law in laws:
        how = "closed-form root" if law["m"] <= 2 else "40 safeguarded Newton steps"
        print(f"  {law['model']} (m = {law['m']}, {how})")
        print(f"    compiled C via ctypes        : {law['compiled_us']:7.2f} us")
        print(f"    casadi.Function from Python  : {law['function_us']:7.2f} us")
        print(f"    plain Python implementation  : {law['python_us']:7.2f} us")
        print(f"    ratio Function / compiled    : {law['ratio_function_over_compiled']:7.1f} x")
        print(f"    ratio plain Python / compiled: {law['ratio_python_over_compiled']:7.2f} x")
        print(
            f"    max |difference| of the three: {law['max_abs_difference']:.1e};"
            f" generate + compile + load + self-check {law['build_s']:.2f} s"
        )
    print("ITSE tuning of model 4 (tau 0.2 s, dt 0.055 s, horizon 1.25 s)")
    for solver, t in tuning.items():
        print(
            f"  {solver:5s}: first call {t['cold_s'] * 1e3:7.1f} ms (incl. building), warm "
            f"{t['warm_s'] * 1e3:6.1f} ms -> kc {t['kc']:.4f}, ti {t['ti_s']:.4f} s"
        )
    worst_call = max(law["compiled_us"] for law in laws)
    worst_tune = max(t["cold_s"] for t in tuning.values())
    ok_call, ok_tune = worst_call <= FLOOR_CALL_US, worst_tune <= FLOOR_TUNE_S
    print(
        f"floors: compiled call {worst_call:.2f} <= {FLOOR_CALL_US} us: {'ok' if ok_call else 'MISSED'}; "
        f"tuning {worst_tune:.3f} <= {FLOOR_TUNE_S} s: {'ok' if ok_tune else 'MISSED'}"
    )
    if args.json:
        write_json(args.json, {"laws": laws, "tuning": tuning, "floors_met": ok_call and ok_tune})
    return 0 if ok_call and ok_tune else 1


def _best_warm(model, solver: str, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        tune_itse(model, TuneOptions(solver=solver))
        best = min(best, time.perf_counter() - t0)
    return best


if __name__ == "__main__":
    sys.exit(main())

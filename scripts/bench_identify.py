"""Benchmark: identify the model-4 structure (n=2, m=2, u=v^2) on paper-like closed-loop data.

Ours: ``thermo_casadi.identify.fit`` (Levenberg-Marquardt on the CasADi
residual with its exact Jacobian). Baseline: ``scipy.optimize.least_squares``
(MINPACK Levenberg-Marquardt) with a finite-difference Jacobian on a numpy
simulation of the same model (exact ZOH via ``scipy.linalg.expm``, one
matrix-vector product per sample). Both start from the same point -- paper
model 4's parameters 30 % off, alternately up and down -- and must reach the
same optimum. Prints both wall times (best of a few runs: the machine is
shared) and the ratio, the one-off build time separately, our time with the
automatic start, and how our time grows with the record length.

    python scripts/bench_identify.py [--samples 10000] [--sizes 2500 5000 10000 40000]

Needs the ``bench`` extra (scipy) for the baseline.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares

from thermo_casadi.identify import FitOptions, fit
from thermo_casadi.identify.synthetic import ClosedLoopSettings, closed_loop_dataset
from thermo_casadi.model import paper_model

DT = 0.055


def data(n: int, seed: int):
    """Paper-like closed-loop record of ``n`` samples (model 4 plant, rough PI, 0.05 C noise)."""
    return closed_loop_dataset(ClosedLoopSettings(seed=seed, duration_s=n * DT))


def numpy_residual(phi: np.ndarray, v: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Baseline residual y - yhat: phi = [a1, a2, b1, b2, p1, ambient], steady start."""
    a1, a2, b1, b2, p1, amb = phi
    A = np.array([[0.0, -a2], [1.0, -a1]])
    B = np.array([b2, b1])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, B
    E = expm(M * DT)
    Ad, Bd = E[:2, :2], E[:2, 2]
    u = v * v
    q = u + p1 * u * u
    x = np.linalg.solve(-A, B * q[0])
    yhat = np.empty(v.size)
    for k in range(v.size):
        yhat[k] = x[1]
        x = Ad @ x + Bd * q[k]
    return y - (yhat + amb)


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Smallest wall time of ``repeat`` runs, and the last result."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[2_500, 5_000, 10_000, 40_000])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    truth = paper_model(4)
    structure = truth.structure
    names = [*structure.param_names, "ambient_c"]
    start = {k: v * (1.3 if i % 2 == 0 else 0.7) for i, (k, v) in enumerate(truth.params.items())}

    d = data(args.samples, seed=1)
    start["ambient_c"] = float(d.temperature_c[0])
    given = FitOptions(start=start)
    t0 = time.perf_counter()
    first = fit(structure, d, given)
    first_s = time.perf_counter() - t0
    ours_s, ours = best_of(lambda: fit(structure, d, given), args.repeat)
    auto_s, auto = best_of(lambda: fit(structure, d, FitOptions()), args.repeat)

    x0 = np.array([start[k] for k in names])
    calls = [0]

    def counted(phi: np.ndarray, v: np.ndarray, y: np.ndarray) -> np.ndarray:
        calls[0] += 1  # scipy's nfev leaves out the finite-difference evaluations
        return numpy_residual(phi, v, y)

    base_s, base = best_of(
        lambda: least_squares(
            counted, x0, jac="2-point", method="lm", x_scale="jac",
            xtol=1e-10, ftol=1e-12, gtol=1e-12, args=(d.voltage_v, d.temperature_c),
        ),
        max(1, args.repeat - 1),
    )  # fmt: skip
    ours_phi = np.array([ours.estimated[k] for k in names])
    rel = np.max(np.abs(base.x / ours_phi - 1.0))
    rel_auto = np.max(np.abs(np.array([auto.estimated[k] for k in names]) / ours_phi - 1.0))
    cost_base = 0.5 * float(base.fun @ base.fun) / base.fun.size

    print(
        f"model-4 structure, {args.samples} samples of closed-loop data (paper model 4 plant, 0.05 C noise)"
    )
    print("common start: paper model 4 with every parameter 30 % off (alternately up and down)")
    print(
        f"  ours, first fit (builds CasADi functions): {first_s:7.3f} s  (build {first.solver.build_s:.3f} s)"
    )
    print(
        f"  ours, same structure again (best of {args.repeat}): {ours_s:7.3f} s  (build "
        f"{ours.solver.build_s:.4f} s; {ours.solver.iterations} iterations, {ours.solver.evaluations} "
        f"residual evaluations)"
    )
    per_run = calls[0] // max(1, args.repeat - 1)
    print(f"  scipy least_squares, FD Jacobian, numpy: {base_s:7.3f} s  ({per_run} residual evaluations)")
    print(f"  ratio baseline / ours: {base_s / ours_s:.1f}x")
    print(
        f"  same optimum: max relative parameter difference {rel:.1e}; V ours {ours.metrics['v']:.9e}, "
        f"baseline {cost_base:.9e}"
    )
    print(
        f"  ours with the automatic start instead: {auto_s:.3f} s ({auto.solver.iterations} iterations, "
        f"same optimum to {rel_auto:.1e})"
    )

    t0 = time.perf_counter()
    jit_first = fit(structure, d, FitOptions(start=start, jit=True))
    jit_first_s = time.perf_counter() - t0
    jit_s, jit = best_of(lambda: fit(structure, d, FitOptions(start=start, jit=True)), args.repeat)
    if jit.solver.jit:
        rel_jit = np.max(np.abs(np.array([jit.estimated[k] for k in names]) / ours_phi - 1.0))
        print(
            f"  optional jit (C via the shell compiler): first fit {jit_first_s:.3f} s (compile "
            f"{jit_first.solver.build_s:.3f} s), again {jit_s:.3f} s, ratio {base_s / jit_s:.1f}x, "
            f"same optimum to {rel_jit:.1e}"
        )
    else:
        print(f"  optional jit: unavailable here ({'; '.join(jit.warnings)})")

    print("\nscaling with record length (ours, LM, automatic start; 'first' builds, 'again' re-uses):")
    print(f"  {'N':>7}  {'first s':>8}  {'build s':>8}  {'again s':>8}  {'us/sample':>9}  {'iterations':>10}")
    for n in args.sizes:
        dn = data(n, seed=3)
        t0 = time.perf_counter()
        r1 = fit(structure, dn, FitOptions())
        t1 = time.perf_counter() - t0
        t2, r2 = best_of(lambda dn=dn: fit(structure, dn, FitOptions()), args.repeat)
        print(
            f"  {n:7d}  {t1:8.3f}  {r1.solver.build_s:8.3f}  {t2:8.3f}  {1e6 * t2 / n:9.2f}  "
            f"{r2.solver.iterations:10d}"
        )


if __name__ == "__main__":
    main()

"""Print what the gains check of ``run --controller gains.json`` finds for a few gains on model 4.

The check (thermo_casadi.control.checks) simulates the controller on its own
model through 2 C steps at 60 C and a 55 -> 95 -> 55 C cycle with the board's
one-sample delay, and refuses more than 50 % overshoot of a step or a hold
that still swings. Run: ``python scripts/closed_loop_check.py``.
"""

from __future__ import annotations

import time

from thermo_casadi.control.checks import simulate_check
from thermo_casadi.control.law import Gains
from thermo_casadi.control.presets import build_named
from thermo_casadi.model import default_model
from thermo_casadi.runtime.prepare import paper_tuned_gains


def main() -> None:
    """One line per (controller, gains): worst overshoot, calm or not, pass or refuse, check time."""
    model = default_model()
    tuned = paper_tuned_gains(model)
    cases = [
        ("default", tuned),
        ("default", Gains(1e6, tuned.ti_s)),
        ("paper", tuned),
        ("paper", Gains(5 * tuned.kc, tuned.ti_s)),
        ("paper", Gains(tuned.kc, tuned.ti_s / 20)),
    ]
    for name, gains in cases:
        law = build_named(name, model, gains, 3.5)
        t0 = time.perf_counter()
        check = simulate_check(law)
        ms = (time.perf_counter() - t0) * 1e3
        a, b = check.worst_step
        print(
            f"{name:8s} kc {gains.kc:<9.4g} ti {gains.ti_s:.4f} s: worst overshoot "
            f"{100 * check.worst_overshoot_fraction:6.1f} % of the {a:g} -> {b:g} C step, "
            f"calms down {'yes' if check.settled else 'no '}, {'pass' if check.ok else 'REFUSED'} "
            f"({ms:.0f} ms)"
        )


if __name__ == "__main__":
    main()

"""Fit a few TCLab plant parameters to measured records (how configs/plants/tclab.yaml's defaults were found).

Least squares on T1 and (weighted by ``--t2-weight``) T2 over the training
records, with our energy balance replayed as ``scripts/tclab_fidelity.py``
does; each record's residuals are divided by ``TCLabModel``'s T1 RMSE on it
and by the square root of its row count, so that every record counts alike,
relative to the model the emulator is compared with. Heater 2's power per
% is tied to heater 1's: the same circuit at the sketch's PWM limit
``P2 = 100`` of ``P1 = 200``, half the power at 100 %. The parameters are fitted on a log scale from
the built-in defaults (three starts, the best kept), then every record
(training and held-out) is scored.

    python scripts/tclab_fit.py [--train NAME,NAME] [--keys KEY,KEY]

KEY: a TCLabParams field (default: alpha1_w_per_pct, coupling_area_m2, mass_kg, tau_sensor_s).

NAME is a record's stem in tests/data/tclab/ (default: all of them).
Deterministic; takes about a minute on a shared 2-core VM.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from thermo_casadi.board.tclab_plant import TCLabParams
from thermo_casadi.board.tclab_replay import (
    load_record,
    replay_ours,
    replay_ours_both,
    replay_tclab_model,
    score,
)

RECORDS = Path(__file__).resolve().parent.parent / "tests" / "data" / "tclab"
KEYS = ("alpha1_w_per_pct", "coupling_area_m2", "mass_kg", "tau_sensor_s")


def fit(train: list[str], keys: tuple[str, ...], base: TCLabParams, t2_weight: float = 0.5) -> TCLabParams:
    """The parameters ``keys`` that best fit T1 (and T2, weighted) of the records ``train``.

    The rest come from ``base``; heater 2's ``alpha2`` follows ``alpha1`` times ``pwm_ref2 / pwm_ref1``
    (the same heater circuit at half the sketch's PWM limit), unless it is one of ``keys``.
    """
    records = {p.stem: load_record(p) for p in sorted(RECORDS.glob("*.csv"))}
    scale = {n: score(replay_tclab_model(records[n]), records[n].t1).rmse_c for n in train}
    x0 = np.array([getattr(base, k) for k in keys])

    def params(x: np.ndarray) -> TCLabParams:
        p = base.replace(**{k: float(v) for k, v in zip(keys, x0 * np.exp(x), strict=True)})
        if "alpha2_w_per_pct" not in keys:
            p = p.replace(alpha2_w_per_pct=p.alpha1_w_per_pct * p.pwm_ref2 / p.pwm_ref1)
        return p

    def residuals(x: np.ndarray) -> np.ndarray:
        p = params(x)
        parts = []
        for n in train:
            t1, t2 = replay_ours_both(records[n], p)
            err1, err2 = np.array(t1) - np.array(records[n].t1), np.array(t2) - np.array(records[n].t2)
            parts += [err1 / scale[n] / np.sqrt(err1.size), t2_weight * err2 / scale[n] / np.sqrt(err2.size)]
        return np.concatenate(parts)

    # two starts far from the course's 2 cm^2 of coupling: a local minimum sits near zero coupling
    starts = [np.zeros(len(keys))] + [
        np.array([c if k.startswith("coupling") else s for k in keys]) for c, s in ((1.5, 0.5), (2.0, 0.3))
    ]
    best = min((least_squares(residuals, s, bounds=(-3.0, 3.5)) for s in starts), key=lambda sol: sol.cost)
    return params(best.x)


def main(argv: list[str] | None = None) -> None:
    """Fit, then print the parameters and every record's score (JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", default="", help="comma-separated record names (default: all)")
    ap.add_argument("--keys", default=",".join(KEYS), help="comma-separated TCLabParams fields to fit")
    ap.add_argument("--t2-weight", type=float, default=0.5, help="weight of T2's residuals (default 0.5)")
    args = ap.parse_args(argv)
    names = [p.stem for p in sorted(RECORDS.glob("*.csv"))]
    train = [n for n in args.train.split(",") if n] or names
    keys = tuple(k for k in args.keys.split(",") if k)
    # fit from the course's numbers, not from defaults that are themselves this script's output
    course = TCLabParams(
        alpha1_w_per_pct=0.01,
        alpha2_w_per_pct=0.0075,
        coupling_area_m2=2.0e-4,
        mass_kg=0.004,
        tau_sensor_s=20.0,
    )
    p = fit(train, keys, course, args.t2_weight)
    out: dict[str, object] = {
        "train": train,
        "fitted": {k: round(getattr(p, k), 6) for k in (*keys, "alpha2_w_per_pct")},
        "records": {},
    }
    for n in names:
        rec = load_record(RECORDS / f"{n}.csv")
        ours, theirs = score(replay_ours(rec, p), rec.t1), score(replay_tclab_model(rec), rec.t1)
        out["records"][n] = {  # type: ignore[index]
            "role": "train" if n in train else "held out",
            "ours_rmse_c": round(ours.rmse_c, 2),
            "tclabmodel_rmse_c": round(theirs.rmse_c, 2),
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

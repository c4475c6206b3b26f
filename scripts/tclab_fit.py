"""Fit a few TCLab plant parameters to measured records (how configs/plants/tclab.yaml's defaults were found).

Least squares on T1 over the training records, with our energy balance
replayed as ``scripts/tclab_fidelity.py`` does; each record's residuals are
divided by ``TCLabModel``'s RMSE on it and by the square root of its row
count, so that every record counts alike, relative to the model the
emulator is compared with. The parameters are fitted on a log scale from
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
from thermo_casadi.board.tclab_replay import load_record, replay_ours, replay_tclab_model, score

RECORDS = Path(__file__).resolve().parent.parent / "tests" / "data" / "tclab"
KEYS = ("alpha1_w_per_pct", "coupling_area_m2", "mass_kg", "tau_sensor_s")


def fit(train: list[str], keys: tuple[str, ...], base: TCLabParams) -> TCLabParams:
    """The parameters ``keys`` that best fit T1 of the records ``train`` (the rest from ``base``)."""
    records = {p.stem: load_record(p) for p in sorted(RECORDS.glob("*.csv"))}
    scale = {n: score(replay_tclab_model(records[n]), records[n].t1).rmse_c for n in train}
    x0 = np.array([getattr(base, k) for k in keys])

    def params(x: np.ndarray) -> TCLabParams:
        return base.replace(**{k: float(v) for k, v in zip(keys, x0 * np.exp(x), strict=True)})

    def residuals(x: np.ndarray) -> np.ndarray:
        p = params(x)
        parts = []
        for n in train:
            err = np.array(replay_ours(records[n], p)) - np.array(records[n].t1)
            parts.append(err / scale[n] / np.sqrt(err.size))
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
    p = fit(train, keys, course)
    out: dict[str, object] = {
        "train": train,
        "fitted": {k: round(getattr(p, k), 6) for k in keys},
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

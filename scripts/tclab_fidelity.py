"""How well our TCLab emulator and the ``tclab`` package's ``TCLabModel`` track measured TCLab records.

Each record's heater inputs (Q1, Q2) are replayed through our energy balance
(``TCLabPlant`` with the given plant file's numbers, noise-free) and through
``TCLabModel``'s equations, both started from the record's first T1 / T2
(ambient: their mean); the script prints the RMSE and largest error of T1
for each and which tracks better (``thermo_casadi/board/tclab_replay.py``).

    python scripts/tclab_fidelity.py [--plant configs/plants/tclab.yaml] [--json] [RECORD.csv ...]

Without records: every ``tests/data/tclab/*.csv`` (their sources are in
their ``#`` lines and docs/tclab.md). Deterministic: the same on any machine
to the printed digits.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from thermo_casadi.board.tclab_plant import load_tclab_params
from thermo_casadi.board.tclab_replay import load_record, replay_ours, replay_tclab_model, score
from thermo_casadi.errors import ThermoCasadiError

RECORDS = Path(__file__).resolve().parent.parent / "tests" / "data" / "tclab"


def compare(paths: list[Path], plant: str | None) -> list[dict[str, object]]:
    """One row per record: both models' T1 RMSE and largest error, C, and the better one."""
    params = load_tclab_params(plant)
    rows = []
    for path in paths:
        rec = load_record(path)
        ours, theirs = score(replay_ours(rec, params), rec.t1), score(replay_tclab_model(rec), rec.t1)
        rows.append(
            {
                "record": rec.name,
                "rows": len(rec.time_s),
                "ours_rmse_c": round(ours.rmse_c, 2),
                "ours_max_c": round(ours.max_c, 2),
                "tclabmodel_rmse_c": round(theirs.rmse_c, 2),
                "tclabmodel_max_c": round(theirs.max_c, 2),
                "better": "ours" if ours.rmse_c < theirs.rmse_c else "TCLabModel",
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    """Print the comparison (a table, or ``--json``); exit status 2 on a bad record or plant file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "records", nargs="*", type=Path, help="record CSV files (default: tests/data/tclab/*.csv)"
    )
    ap.add_argument("--plant", default=None, help="a kind: tclab plant file (default: the built-in defaults)")
    ap.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    args = ap.parse_args(argv)
    paths = args.records or sorted(RECORDS.glob("*.csv"))
    try:
        rows = compare(paths, args.plant)
    except ThermoCasadiError as exc:
        print(f"tclab_fidelity: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'record':28s} {'rows':>5s}  {'ours RMSE/max C':>16s}  {'TCLabModel RMSE/max C':>22s}  better")
    for r in rows:
        ours = f"{r['ours_rmse_c']:.2f} / {r['ours_max_c']:.2f}"
        theirs = f"{r['tclabmodel_rmse_c']:.2f} / {r['tclabmodel_max_c']:.2f}"
        print(f"{r['record']:28s} {r['rows']:5d}  {ours:>16s}  {theirs:>22s}  {r['better']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

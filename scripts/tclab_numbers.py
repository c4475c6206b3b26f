"""The numbers docs/tclab.md gives for the emulated TCLab's default plant, as JSON.

Heater 1 at 100 % (alpha1 * 100 W at the default P1 = 200), heater 2 off, from the
ambient, noise-free, 1 s steps of ``TCLabPlant``: T1 and T2 after an hour,
the time to 63 % of T1's rise, T1 after 10 min; and the ``tclab`` package's
``TCLabModel`` equations on the same input for comparison (``thermo_casadi/board/tclab_replay.py``
integrates the formulas of its source, tclab 1.0.0, without importing it).

    python scripts/tclab_numbers.py
"""

from __future__ import annotations

import json

from thermo_casadi.board.tclab_plant import TCLabParams, TCLabPlant
from thermo_casadi.board.tclab_replay import TCLabRecord, replay_tclab_model

HOUR = 3600


def ours() -> dict[str, float]:
    """Our energy balance at Q1 = 100 %."""
    params = TCLabParams()
    plant = TCLabPlant(params)
    t1 = []
    for _ in range(HOUR):
        plant.step(200, 0, 1.0)
        t1.append(plant.sensor_c[0])
    rise = t1[-1] - params.ambient_c
    t63 = next(k + 1 for k, t in enumerate(t1) if t - params.ambient_c >= 0.632 * rise)
    return {
        "t1_1h_c": round(t1[-1], 2),
        "t2_1h_c": round(plant.sensor_c[1], 2),
        "t63_s": t63,
        "t1_600s_c": round(t1[599], 2),
    }


def tclab_model() -> dict[str, float]:
    """``TCLabModel``'s equations (0.2 s Euler steps) at Q1 = 100 %, P1 = 200, ambient 21 C."""
    n = HOUR + 1
    hold = TCLabRecord(
        "q1_100", "", tuple(float(k) for k in range(n)), (100.0,) * n, (0.0,) * n, (21.0,) * n, (21.0,) * n
    )
    t1 = replay_tclab_model(hold)[1:]
    rise = t1[-1] - 21.0
    t63 = next(k + 1 for k, t in enumerate(t1) if t - 21.0 >= 0.632 * rise)
    return {"t1_1h_c": round(t1[-1], 2), "t63_s": t63, "t1_600s_c": round(t1[599], 2)}


def main() -> None:
    """Print the numbers."""
    print(json.dumps({"ours": ours(), "tclab_TCLabModel": tclab_model()}, indent=2))


if __name__ == "__main__":
    main()

"""The five models of Table 1 of the paper, and the default model (model 4).

Table 1 of "Modeling and control of thermal microsystems" lists the estimated
parameters of five second-order structures fitted to the same data. Model 1's
row is garbled in the source: ``a2`` is not printed. We set ``a2`` so that its
DC gain equals model 4's (7.957 C per V^2), which keeps the printed ``a1`` and
``b2``; its numbers are indicative only.
"""

from __future__ import annotations

from .hammerstein import HammersteinModel
from .structure import Structure

PAPER_SOURCE = "Table 1 of 'Modeling and control of thermal microsystems'"
PAPER_DT_S = 0.055
PAPER_AMBIENT_C = 25.0

_MODEL4_DC_GAIN = 2.236 / 0.281

#: Table 1: (structure, params, ISE reported by the paper).
TABLE1: dict[int, tuple[Structure, dict[str, float], float]] = {
    1: (
        Structure(n=2, m=1, input="v2", zero=False),
        {"a1": 177.4, "a2": round(84.98 / _MODEL4_DC_GAIN, 3), "b2": 84.98},
        1232.4,
    ),
    2: (Structure(n=2, m=1, input="v"), {"a1": 5.974, "a2": 1.028, "b1": 56.70, "b2": 27.92}, 1464.5),
    3: (Structure(n=2, m=1, input="v2"), {"a1": 2.246, "a2": 0.195, "b1": 9.090, "b2": 1.666}, 122.7),
    4: (
        Structure(n=2, m=2, input="v2"),
        {"a1": 2.657, "a2": 0.281, "b1": 9.781, "b2": 2.236, "p1": 0.0129},
        18.43,
    ),
    5: (
        Structure(n=2, m=3, input="v2"),
        {"a1": 2.604, "a2": 0.272, "b1": 9.790, "b2": 2.194, "p1": 0.0142, "p2": 0.0010},
        17.84,
    ),
}

_NOTES = {
    1: " Row garbled in the source: a2 is not printed; a2 = b2 / 7.957 gives model 4's DC gain"
    " (indicative only).",
}


def paper_model(number: int = 4) -> HammersteinModel:
    """Model ``number`` (1-5) of Table 1, at the paper's dt = 0.055 s and ambient 25 C.

    Raises
    ------
    ValueError
        If ``number`` is not 1-5.
    """
    if number not in TABLE1:
        raise ValueError(f"paper model {number!r}: expected one of 1, 2, 3, 4, 5")
    structure, params, ise = TABLE1[number]
    return HammersteinModel(
        structure=structure,
        params=params,
        ambient_c=PAPER_AMBIENT_C,
        dt_s=PAPER_DT_S,
        name=f"paper_table1_model{number}",
        source=f"{PAPER_SOURCE}, model {number} (paper ISE {ise}).{_NOTES.get(number, '')}",
    )


def default_model() -> HammersteinModel:
    """Paper model 4: the default wherever a model is needed and none is given."""
    return paper_model(4)

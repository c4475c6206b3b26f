"""Robust tuning: the PI gains that keep the most chips of a batch in spec.

The ITSE tuner (:mod:`thermo_casadi.control.tuning`) fits the gains to one
model. Here the figure that matters is measured directly: for each
``(kc, ti)`` of a grid around the ITSE gains, the whole *training* batch runs
the program through the batch simulation -- the grid is a batch dimension:
every chip once per gain pair, all in one compiled loop, each chip-run with
its own gains as parameters of the law (one library for the whole grid) --
and the gains with the
largest fraction in spec win; ties go to the smaller mean of each chip's
worst figure relative to the spec (overshoot / limit, hold error / limit).
Validate on a batch drawn with another seed (``thermo-casadi robustness
--tune`` does).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..board.simconfig import SimConfig
from ..control.law import ControlLaw
from ..pcr.program import Program
from ..serialize import write_json
from .batch import FIGURE_COLUMNS, simulate_batch
from .controller import ControllerRecipe, build_from_recipe, load_law_model
from .evaluate import Spec, chip_figures

#: Grid around the ITSE gains: factors on kc and on ti.
KC_FACTORS = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5)
TI_FACTORS = (0.8, 1.0, 1.3, 1.6)


@dataclass(frozen=True)
class GridPoint:
    """One tried tuning and how the training batch did with it.

    Attributes
    ----------
    kc, ti_s
        The gains.
    fraction_in_spec
        Share of the training chips in spec.
    mean_worst_ratio
        Mean over chips of ``max(overshoot / limit, hold error / limit)``.
    """

    kc: float
    ti_s: float
    fraction_in_spec: float
    mean_worst_ratio: float


#: Chip-runs per batch of the grid (grid points x training chips), so memory stays bounded.
GRID_BATCH = 2400


def gains_params(recipe: ControllerRecipe, law: ControlLaw, kc: float, ti_s: float) -> np.ndarray:
    """The law's parameter vector with the gains ``(kc, ti_s)`` (``tt_s`` follows ``ti`` unless set).

    Parameters
    ----------
    recipe
        The controller (its ``params``, if given, are the base).
    law
        The law built from ``recipe``.
    kc, ti_s
        The gains.

    Returns
    -------
    numpy.ndarray
    """
    names = law.param_names
    p = np.array(recipe.params if recipe.params is not None else law.params, dtype=float)
    p[names.index("kc")] = kc
    p[names.index("ti_s")] = ti_s
    if recipe.options.get("tracking_time_s") is None:
        p[names.index("tt_s")] = ti_s  # the back-calculation time follows ti, as when built
    return p


def score_grid(
    recipe: ControllerRecipe,
    chips: Sequence[SimConfig],
    program: Program,
    spec: Spec,
    gains: Sequence[tuple[float, float]],
    final_hold_s: float = 10.0,
) -> list[GridPoint]:
    """Every ``(kc, ti_s)`` of ``gains`` on ``chips``: the grid as a batch dimension.

    Each chip runs once per gain pair, all in one batch (the gains are per-chip
    parameters of the compiled law: one library, one loop), cut into batches of
    :data:`GRID_BATCH` chip-runs. A chip-run's log does not depend on the others
    in its batch, so this is what one batch per gain pair gives.

    Parameters
    ----------
    recipe
        The controller (its law, with the gains replaced in its parameter vector).
    chips
        The training chips.
    program
        The program.
    spec
        The spec.
    gains
        The ``(kc, ti_s)`` pairs to try.
    final_hold_s
        Length of a final ``hold_s: 0`` step.

    Returns
    -------
    list of GridPoint
        One per gain pair, in order.
    """
    law = build_from_recipe(recipe)
    per_batch = max(1, GRID_BATCH // max(1, len(chips)))
    points = []
    for g0 in range(0, len(gains), per_batch):
        part = gains[g0 : g0 + per_batch]
        params = np.stack([gains_params(recipe, law, kc, ti) for kc, ti in part for _ in chips])
        result = simulate_batch(
            law, list(chips) * len(part), program, params=params, final_hold_s=final_hold_s,
            columns=FIGURE_COLUMNS,
        )  # fmt: skip
        for j, (kc, ti) in enumerate(part):
            ok, worst = [], []
            for i in range(j * len(chips), (j + 1) * len(chips)):
                f = chip_figures(result.log(i), result.status[i], spec, {})
                ok.append(f["in_spec"])
                over = (f["overshoot_c"] or 0.0) / spec.max_overshoot_c
                hold = (f["hold_error_c"] if f["hold_error_c"] is not None else 1e3) / spec.max_hold_error_c
                worst.append(max(over, hold))
            points.append(GridPoint(kc, ti, float(np.mean(ok)), float(np.mean(worst))))
    return points


def score_gains(
    recipe: ControllerRecipe,
    chips: Sequence[SimConfig],
    program: Program,
    spec: Spec,
    kc: float,
    ti_s: float,
    final_hold_s: float = 10.0,
) -> GridPoint:
    """Run ``chips`` with the law of ``recipe`` at gains ``(kc, ti_s)``; the fraction in spec.

    Parameters
    ----------
    recipe
        The controller (its law, with the gains replaced in its parameter vector).
    chips
        The training chips.
    program
        The program.
    spec
        The spec.
    kc, ti_s
        The gains to try.
    final_hold_s
        Length of a final ``hold_s: 0`` step.

    Returns
    -------
    GridPoint
    """
    return score_grid(recipe, chips, program, spec, [(kc, ti_s)], final_hold_s)[0]


def robust_gains(
    recipe: ControllerRecipe,
    chips: Sequence[SimConfig],
    program: Program,
    spec: Spec,
    *,
    kc_factors: Sequence[float] = KC_FACTORS,
    ti_factors: Sequence[float] = TI_FACTORS,
    final_hold_s: float = 10.0,
    log: Callable[[str], None] = print,
) -> tuple[ControllerRecipe, list[GridPoint]]:
    """The recipe with the gains of the grid that keep the most training chips in spec.

    Parameters
    ----------
    recipe
        The controller to retune (a ``model_following`` or ``linearizing`` law; ``params`` passed).
    chips
        The training batch.
    program
        The program the spec is judged on.
    spec
        The spec.
    kc_factors, ti_factors
        The grid, as factors on the recipe's ``kc`` and ``ti_s``.
    final_hold_s
        Length of a final ``hold_s: 0`` step.
    log
        Where one line per grid point goes.

    Returns
    -------
    tuple
        ``(tuned recipe, every grid point tried)``.
    """
    kc0, ti0 = recipe.gains["kc"], recipe.gains["ti_s"]
    grid = [(kc0 * fk, ti0 * ft) for fk in kc_factors for ft in ti_factors]
    points = score_grid(recipe, chips, program, spec, grid, final_hold_s)
    for point in points:
        log(
            f"  kc {point.kc:.4f}  ti {point.ti_s:.4f} s: {100 * point.fraction_in_spec:5.1f} % in spec, "
            f"mean worst/limit {point.mean_worst_ratio:.3f}"
        )
    best = max(points, key=lambda p: (p.fraction_in_spec, -p.mean_worst_ratio))
    gains = {"kc": best.kc, "ti_s": best.ti_s}
    law = build_from_recipe(recipe)
    params = None
    if recipe.params is not None or law.params.size:
        params = tuple(float(x) for x in gains_params(recipe, law, best.kc, best.ti_s))
    tuned = replace(recipe, label=f"{recipe.label}, robust gains", gains=gains, params=params)
    return tuned, points


def write_gains_file(
    path: Any, recipe: ControllerRecipe, points: list[GridPoint], training: dict[str, Any]
) -> Any:
    """A ``gains.json`` for the tuned gains (``run --controller default:FILE`` reads it), with the grid.

    Parameters
    ----------
    path
        The file to write.
    recipe
        The tuned controller.
    points
        The grid that was tried.
    training
        How the training batch was drawn (recorded).

    Returns
    -------
    Path
    """
    model = load_law_model(recipe)
    return write_json(
        path,
        {
            "kc": recipe.gains["kc"],
            "ti_s": recipe.gains["ti_s"],
            "discretisation": recipe.options.get("discretisation", "before"),
            "model": model.to_dict(),
            "tuned_by": "thermo-casadi robustness --tune (largest fraction of a training batch in spec)",
            "training": training,
            "grid": [vars(p) for p in points],
        },
    )

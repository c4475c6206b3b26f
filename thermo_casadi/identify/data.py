"""Checking datasets before they are fitted: one clear error per problem.

The prediction-error problem assumes a fixed sample grid, finite numbers and
an input that moves. Anything else is refused here with an
:class:`~thermo_casadi.errors.IdentificationError` that names the dataset and
what is wrong, because a fit on such data returns numbers that look fine and
are not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..dataset import Dataset
from ..errors import IdentificationError

#: Largest allowed deviation of one time step from the sample time, relative.
DT_TOLERANCE = 0.01
#: Fewest samples per free parameter (and in total) that a fit accepts.
SAMPLES_PER_PARAMETER = 5
MIN_SAMPLES = 20


@dataclass(frozen=True)
class Experiment:
    """One checked record: heater voltage in, temperature out, on a fixed grid.

    Attributes
    ----------
    name
        Label used in messages and reports (the file name).
    t_s, voltage_v, temperature_c
        Equal-length arrays (s, V, C).
    dt_s
        Sample time (s).
    power_mw, film_ohm
        The heater power the board measured per sample (``1000 v^2 / R``) and the
        film resistance, when the dataset has these columns (else ``None``).
    """

    name: str
    t_s: np.ndarray
    voltage_v: np.ndarray
    temperature_c: np.ndarray
    dt_s: float
    power_mw: np.ndarray | None = None
    film_ohm: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_s.size)

    def drive(self, input_kind: str) -> np.ndarray:
        """The sequence a structure's ``u_of_v`` takes: the voltage, or the power for ``input: power``."""
        if input_kind != "power":
            return self.voltage_v
        if self.power_mw is None:
            raise IdentificationError(
                f"{self.name}: input: power needs a power_mw column (heater power per sample, mW); "
                f"record the dataset with this version of thermo-casadi experiment, or use input: v2"
            )
        return self.power_mw

    def head(self, k: int) -> Experiment:
        """The first ``k`` samples."""
        cut = None if self.power_mw is None else self.power_mw[:k]
        ohm = None if self.film_ohm is None else self.film_ohm[:k]
        return Experiment(
            self.name, self.t_s[:k], self.voltage_v[:k], self.temperature_c[:k], self.dt_s, cut, ohm
        )


def check_dataset(dataset: Dataset, name: str | None = None) -> Experiment:
    """Validate one dataset for identification.

    Parameters
    ----------
    dataset
        The record to check.
    name
        Label for messages (default: the dataset's file name).

    Returns
    -------
    Experiment

    Raises
    ------
    IdentificationError
        On NaN or infinite values, fewer than two samples, time that does not
        increase, an uneven sample time, or a sidecar ``dt_s`` that disagrees
        with the time column.
    """
    label = name or _label(dataset, 0, 1)
    t, v, y = dataset.t_s, dataset.voltage_v, dataset.temperature_c
    if len(dataset) < 2:
        raise IdentificationError(f"{label}: {len(dataset)} sample(s); need at least {MIN_SAMPLES}")
    for column, arr in (("t_s", t), ("voltage_v", v), ("temperature_c", y)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise IdentificationError(
                f"{label}: column {column} has {bad.size} NaN/infinite value(s), first at data row "
                f"{bad[0] + 1} (t index {bad[0]}); remove or interpolate them before fitting"
            )
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise IdentificationError(
            f"{label}: time does not increase at data row {k + 2}: t_s = {t[k]:g} then {t[k + 1]:g}"
        )
    dt = float(np.median(steps))
    worst = int(np.argmax(np.abs(steps - dt)))
    if abs(steps[worst] - dt) > DT_TOLERANCE * dt:
        raise IdentificationError(
            f"{label}: uneven sample time: step {steps[worst]:.6g} s at data row {worst + 2} vs the "
            f"median {dt:.6g} s (allowed +-{DT_TOLERANCE:.0%}); the model needs a fixed grid -- "
            f"resample the record or split it at the gap"
        )
    if "dt_s" in dataset.meta:
        meta_dt = float(dataset.meta["dt_s"])
        if not abs(meta_dt - dt) <= DT_TOLERANCE * dt:
            raise IdentificationError(
                f"{label}: the sidecar says dt_s = {meta_dt:g} but the time column steps by {dt:.6g} s"
            )
    extra = {}
    for column in ("power_mw", "film_ohm"):
        if column in dataset.columns:
            arr = np.asarray(dataset.columns[column], dtype=float)
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise IdentificationError(
                    f"{label}: column {column} has {bad.size} NaN/infinite value(s), first at data row "
                    f"{bad[0] + 1}; remove or interpolate them before fitting"
                )
            extra[column] = arr
    return Experiment(name=label, t_s=t, voltage_v=v, temperature_c=y, dt_s=dt, **extra)


def check_experiments(
    datasets: Sequence[Dataset] | Dataset, n_free: int, input_kind: str = "v2"
) -> tuple[Experiment, ...]:
    """Validate datasets for one joint fit (same sample time, enough samples, a moving input).

    Parameters
    ----------
    datasets
        One dataset or several experiments.
    n_free
        Number of free parameters of the fit (sets the minimum sample count).
    input_kind
        ``"v2"``, ``"v"`` or ``"power"``: the model input whose variation is checked.

    Raises
    ------
    IdentificationError
        See :func:`check_dataset`; also when sample times differ between
        experiments, when there are too few samples for the parameters, or when
        the input is constant (then the dynamics are not identifiable).
    """
    if isinstance(datasets, Dataset):
        datasets = [datasets]
    if not datasets:
        raise IdentificationError("no datasets given: need at least one experiment to fit")
    exps = tuple(check_dataset(d, _label(d, i, len(datasets))) for i, d in enumerate(datasets))
    dt0 = exps[0].dt_s
    for e in exps[1:]:
        if abs(e.dt_s - dt0) > DT_TOLERANCE * dt0:
            raise IdentificationError(
                f"{e.name}: sample time {e.dt_s:.6g} s differs from {exps[0].name}'s {dt0:.6g} s; "
                f"a joint fit needs one sample time (resample one of them)"
            )
    total = sum(len(e) for e in exps)
    need = max(MIN_SAMPLES, SAMPLES_PER_PARAMETER * n_free)
    if total < need:
        raise IdentificationError(
            f"too few samples: {total} in {len(exps)} experiment(s) for {n_free} free parameters; "
            f"need at least {need}"
        )
    u = np.concatenate([e.voltage_v**2 if input_kind == "v2" else e.drive(input_kind) for e in exps])
    if np.ptp(u) <= 1e-9 * max(1.0, float(np.max(np.abs(u)))):
        raise IdentificationError(
            f"the input voltage is constant ({exps[0].voltage_v[0]:g} V) in every experiment: the "
            f"dynamics are not identifiable from such data; use a record where the heater voltage "
            f"changes (a step, PRBS, or closed-loop set-point changes)"
        )
    return exps


def _label(dataset: Dataset, i: int, count: int) -> str:
    if dataset.path:
        return str(dataset.path)  # the full path: a user with several folders of records must find it
    if "name" in dataset.meta:
        return str(dataset.meta["name"])
    return "<dataset>" if count == 1 else f"<dataset {i + 1}>"

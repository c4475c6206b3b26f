"""Checking datasets before they are fitted: one clear error per problem.

The prediction-error problem assumes a fixed sample grid, finite numbers and
an input that moves. Anything else is refused here with an
:class:`~thermo_casadi.errors.IdentificationError` that names the dataset and
what is wrong, because a fit on such data returns numbers that look fine and
are not.

:func:`check_record` (and :func:`check_records`, :func:`check_split`) runs on
records as read, before they are resampled, split or fitted: the command line
and job files call it so that the search and ``--structure`` refuse the same
data in the same words, naming the columns as the user gave them
(:func:`column_name`). :func:`check_experiments` is what one fit checks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..dataset import REQUIRED_COLUMNS as REQUIRED
from ..dataset import Dataset
from ..errors import IdentificationError

#: Largest allowed deviation of one time step from the sample time, relative.
DT_TOLERANCE = 0.01
#: Fewest samples per free parameter (and in total) that a fit accepts.
SAMPLES_PER_PARAMETER = 5
MIN_SAMPLES = 20
#: Plausible baseline (lowest level) of a record whose output is a temperature in C.
BASELINE_RANGE_C = (-50.0, 300.0)
#: Output units read as degrees Celsius (the baseline check applies to these only).
CELSIUS_UNITS = ("C", "degC", "°C", "celsius")
#: The option that names each internal column in a foreign CSV (``read_record``'s ``columns_from``).
COLUMN_ROLES = {
    "t_s": ("time", "--time-column"),
    "voltage_v": ("input", "--input-column"),
    "temperature_c": ("output", "--output-column"),
}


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
    _check_finite(dataset, label)
    steps = _check_time(dataset, label)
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
    if not _moves(u):
        d = datasets[0]
        raise IdentificationError(
            f"column {column_name(d, 'voltage_v')} is constant ({exps[0].voltage_v[0]:g} "
            f"{_unit(d, 'input')}) in every experiment ({exps[0].name}"
            f"{f' and {len(exps) - 1} more' if len(exps) > 1 else ''}): {CONSTANT_ADVICE}"
        )
    return exps


#: What to do about an input that does not move.
CONSTANT_ADVICE = (
    "the dynamics are not identifiable from such data; use a record where the input changes "
    "(a step, PRBS, or closed-loop set-point changes)"
)


def column_name(dataset: Dataset, internal: str) -> str:
    """How messages name a column: the user's (``heater (--input-column)``) for a foreign CSV, else ours.

    Parameters
    ----------
    dataset
        The record (``meta["columns_from"]`` maps roles to the user's names, see
        :func:`~thermo_casadi.identify.records.read_record`).
    internal
        ``t_s``, ``voltage_v``, ``temperature_c`` or an optional column.
    """
    role, flag = COLUMN_ROLES.get(internal, (None, None))
    given = dict(dataset.meta.get("columns_from", {}) or {})
    if role is not None and role in given and given[role] != internal:
        return f"{given[role]} ({flag})"
    if internal == "voltage_v" and dataset.input_column != internal:  # the sidecar's input (heater1_pct)
        return dataset.input_column
    if role == "time" and "dt_s" in dataset.meta and "columns_from" in dataset.meta and role not in given:
        return "t_s (from --dt)"
    return internal


def check_record(dataset: Dataset, name: str | None = None) -> None:
    """Refuse a record that cannot be identified from, before anything is fitted or resampled.

    Parameters
    ----------
    dataset
        A record as read (possibly unevenly sampled).
    name
        Label for messages (default: the file).

    Raises
    ------
    IdentificationError
        One line naming the file, the column (the user's name for a foreign
        CSV), the row and the value: fewer than :data:`MIN_SAMPLES` rows (a
        header-only or one-row CSV), NaN or infinite values anywhere, an
        input that never changes, or (for an output in C) a baseline outside
        :data:`BASELINE_RANGE_C`.
    """
    label = name or _where(dataset)
    if len(dataset) < MIN_SAMPLES:
        what = "only a header" if len(dataset) == 0 else f"{len(dataset)} data row(s)"
        raise IdentificationError(
            f"{label}: {what}; identification needs at least {MIN_SAMPLES} samples (rows after the header)"
        )
    _check_finite(dataset, label)
    _check_time(dataset, label)
    check_moving_input(dataset, label)
    unit = _unit(dataset, "output")
    if unit in CELSIUS_UNITS:
        y = dataset.temperature_c
        k = int(np.argmin(y))
        low, high = BASELINE_RANGE_C
        if not low <= y[k] <= high:
            raise IdentificationError(
                f"{label}: column {column_name(dataset, 'temperature_c')} has its lowest value "
                f"{y[k]:g} {unit} at data row {_row(dataset, k)}: a thermal record's baseline is expected in "
                f"{low:g} .. {high:g} C; if the column is not a temperature in C, say its unit with "
                f"--output-unit (e.g. K, mV) or the sidecar's output_unit"
            )


def check_moving_input(
    dataset: Dataset, label: str, start: int = 0, stop: int | None = None, part: str = ""
) -> None:
    """Refuse a record (or its rows ``start .. stop``) whose input never changes.

    Parameters
    ----------
    dataset
        The whole record (rows are counted in it).
    label
        The record's name in messages.
    start, stop
        The piece checked (default: all of it).
    part
        What the piece is, e.g. ``"validation part"`` (named in the message).

    Raises
    ------
    IdentificationError
        Naming the file, the input column, the rows and the constant value.
    """
    stop = len(dataset) if stop is None else stop
    v = dataset.voltage_v[start:stop]
    if v.size and not _moves(v):
        rows = f"data rows {_row(dataset, start)} .. {_row(dataset, stop - 1)}"
        where = f" in the {part} ({rows})" if part else f" ({rows})" if dataset.meta.get("first_row") else ""
        raise IdentificationError(
            f"{label}: column {column_name(dataset, 'voltage_v')} is constant ({v[0]:g} "
            f"{_unit(dataset, 'input')}){where}: {CONSTANT_ADVICE}"
        )


def check_records(records: Sequence[Dataset]) -> None:
    """:func:`check_record` on each record (the same messages in the search and for ``--structure``)."""
    for i, d in enumerate(records):
        check_record(d, _where(d, i, len(records)))


def check_split(dataset: Dataset, start: int) -> None:
    """Refuse a split record whose input is constant in its estimation or its validation part.

    Parameters
    ----------
    dataset
        The whole record.
    start
        First row of the validation part.

    Raises
    ------
    IdentificationError
        Naming the file, the input column, the part and its rows.
    """
    label = _where(dataset)
    check_moving_input(dataset, label, 0, start, "estimation part")
    check_moving_input(dataset, label, start, None, "validation part")


def _where(dataset: Dataset, i: int = 0, count: int = 1) -> str:
    """A record in a data error: its file, and for a piece or a half also its name."""
    if not dataset.path and "file" in dataset.meta and "name" in dataset.meta:
        return f"{dataset.meta['file']} ({dataset.meta['name']})"
    return _label(dataset, i, count)


def _row(dataset: Dataset, k: int) -> int:
    """Data row (from 1) of sample ``k`` in the file: a piece's rows are counted in its whole record."""
    return int(dataset.meta.get("first_row", 0)) + k + 1


def _check_time(dataset: Dataset, label: str) -> np.ndarray:
    """The time steps; refused where time does not increase."""
    t = dataset.t_s
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise IdentificationError(
            f"{label}: time does not increase at data row {_row(dataset, k + 1)}: "
            f"{column_name(dataset, 't_s')} = {t[k]:g} then {t[k + 1]:g}"
        )
    return steps


def _moves(u: np.ndarray) -> bool:
    return bool(np.ptp(u) > 1e-9 * max(1.0, float(np.max(np.abs(u)))))


def _unit(dataset: Dataset, role: str) -> str:
    default = {"input": "V", "output": "C"}[role]
    return str(dataset.meta.get(f"{role}_unit", default))


def _check_finite(dataset: Dataset, label: str) -> None:
    for column in REQUIRED:
        arr = getattr(dataset, column)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise IdentificationError(
                f"{label}: column {column_name(dataset, column)} has {bad.size} NaN/infinite value(s), "
                f"first at data row {_row(dataset, int(bad[0]))} ({arr[bad[0]]}); remove or interpolate "
                "them before fitting"
            )


def _label(dataset: Dataset, i: int, count: int) -> str:
    if dataset.path:
        return str(dataset.path)  # the full path: a user with several folders of records must find it
    if "name" in dataset.meta:
        return str(dataset.meta["name"])
    return "<dataset>" if count == 1 else f"<dataset {i + 1}>"

"""Laboratory records as they come: foreign CSV columns, units, uneven sampling, gaps, splits.

Real records differ from our own logs in ways that stop a fit or spoil it:

* columns named ``time,heater_pct,temp_F`` (or no time column at all);
* timing jitter (an Arduino loop: steps of 0.99 .. 1.02 s) and the odd gap;
* a start in the middle of a transient.

:func:`read_record` maps foreign columns onto ``t_s, voltage_v, temperature_c``
(keeping the units in the metadata), :func:`resample` puts a record on a fixed
grid with the step taken from the median, :func:`split_at_gaps` cuts it where
samples are missing, :func:`starts_at_rest` decides the ``auto`` initial state
and :func:`split_record` cuts one record into estimation and validation parts.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import load_yaml
from ..dataset import REQUIRED_COLUMNS, Dataset, numeric_rows, read_dataset, sidecar_path
from ..errors import ConfigError, IdentificationError

RESAMPLE_METHODS = ("none", "linear", "zoh")
#: A step longer than this many median steps is a gap: it is not interpolated over.
GAP_STEPS = 3.0
#: Default units of a record (sidecar keys ``input_unit`` / ``output_unit``).
DEFAULT_UNITS = {"input": "V", "output": "C"}


@dataclass(frozen=True)
class Sampling:
    """How evenly a record is sampled.

    Attributes
    ----------
    dt_s
        Median time step (the grid step of :func:`resample`).
    min_step_s, max_step_s
        Shortest and longest step.
    jitter_percent
        Standard deviation of the steps, in percent of ``dt_s``.
    worst_percent
        Largest deviation of one step from ``dt_s``, in percent.
    gaps
        ``(row, step_s)`` of every step longer than ``GAP_STEPS * dt_s`` (``row``:
        the data row after the gap, counted from 1).
    """

    dt_s: float
    min_step_s: float
    max_step_s: float
    jitter_percent: float
    worst_percent: float
    gaps: tuple[tuple[int, float], ...]

    def describe(self) -> str:
        """One line: median step, range, jitter and gaps."""
        text = (
            f"median step {self.dt_s:.6g} s, steps {self.min_step_s:.6g} .. {self.max_step_s:.6g} s, "
            f"jitter {self.jitter_percent:.2f} % rms ({self.worst_percent:.1f} % worst)"
        )
        if self.gaps:
            longest = max(g for _, g in self.gaps)
            text += f", {len(self.gaps)} gap(s) > {GAP_STEPS:g} steps (longest {longest:.4g} s)"
        return text


def units_of(dataset: Dataset) -> dict[str, str]:
    """``{"input": ..., "output": ...}`` from the sidecar's ``input_unit`` / ``output_unit`` (V, C)."""
    return {
        "input": str(dataset.meta.get("input_unit", DEFAULT_UNITS["input"])),
        "output": str(dataset.meta.get("output_unit", DEFAULT_UNITS["output"])),
    }


def input_channel_of(dataset: Dataset) -> dict[str, str] | None:
    """The input a record was made with, for its model: ``{"column", "unit"}``; ``None``: ``voltage_v`` in V.

    The column is the dataset's own (``input_column`` of its sidecar) or the
    one ``--input-column`` named; the unit the sidecar's ``input_unit``.
    """
    given = dict(dataset.meta.get("columns_from", {}) or {})
    column = str(given.get("input") or dataset.input_column)
    unit = units_of(dataset)["input"]
    if (column, unit) == ("voltage_v", DEFAULT_UNITS["input"]):
        return None  # the DAQ board's heater volts: the models stay as they were
    return {"column": column, "unit": unit}


def sampling_of(t_s: np.ndarray, gap_steps: float = GAP_STEPS) -> Sampling:
    """Analyse the time column of a record (at least two increasing samples)."""
    steps = np.diff(np.asarray(t_s, dtype=float))
    dt = float(np.median(steps))
    dev = (steps - dt) / dt
    gaps = tuple((int(k) + 2, float(steps[k])) for k in np.flatnonzero(steps > gap_steps * dt))
    return Sampling(
        dt_s=dt,
        min_step_s=float(steps.min()),
        max_step_s=float(steps.max()),
        jitter_percent=100.0 * float(np.sqrt(np.mean(dev**2))),
        worst_percent=100.0 * float(np.max(np.abs(dev))),
        gaps=gaps,
    )


def resample(
    dataset: Dataset, method: str = "linear", gap_steps: float = GAP_STEPS
) -> tuple[Dataset, Sampling]:
    """Put a record on the grid ``t_0 + k dt`` (``dt``: the median step).

    Parameters
    ----------
    dataset
        The record (time increasing).
    method
        The output is interpolated linearly between its samples (a
        temperature is continuous). The input, held from one sample to the
        next as a heater command is, becomes: ``"linear"``: its mean over each
        grid step (the same heat in every step for a linear heater; on the
        steps where it switches, a level between the two); ``"zoh"``: the
        command in force over most of each grid step (its levels are kept,
        each switch moves by up to half a step, without bias: for a two- or
        few-level input and ``m >= 2``); ``"none"``: the record as it is.
    gap_steps
        Refuse when a step is longer than this many median steps (interpolating
        over missing data invents it): split the record with :func:`split_at_gaps`.

    Returns
    -------
    dataset, sampling
        The resampled record (sidecar ``dt_s`` set, ``resampled`` noted) and
        the :class:`Sampling` found before resampling.

    Raises
    ------
    IdentificationError
        On an unknown method, time that does not increase, or a gap.
    """
    if method not in RESAMPLE_METHODS:
        raise IdentificationError(f"resample = {method!r}: expected one of {', '.join(RESAMPLE_METHODS)}")
    t = np.asarray(dataset.t_s, dtype=float)
    _check_increasing(dataset)
    info = sampling_of(t, gap_steps)
    if method == "none":
        return dataset, info
    if info.gaps:
        row, step = info.gaps[0]
        raise IdentificationError(
            f"{dataset.label}: a gap of {step:.6g} s ({step / info.dt_s:.1f} median steps of "
            f"{info.dt_s:.6g} s) "
            f"before data row {row}; resampling does not interpolate over more than {gap_steps:g} steps -- "
            f"split the record there (split_at_gaps: true / --split-at-gaps)"
        )
    n = math.floor((t[-1] - t[0]) / info.dt_s + 1e-9) + 1
    grid = t[0] + info.dt_s * np.arange(n)
    if method == "linear":
        v = _interval_mean(t, dataset.voltage_v, grid, info.dt_s)
    else:  # the command in force at mid-step is the one in force over most of it: levels kept
        mid = np.clip(np.searchsorted(t, grid + 0.5 * info.dt_s, side="right") - 1, 0, t.size - 1)
        v = dataset.voltage_v[mid]
    y = np.interp(grid, t, dataset.temperature_c)
    columns = {k: np.interp(grid, t, c) for k, c in dataset.columns.items()}
    meta = {
        **dict(dataset.meta),
        "dt_s": info.dt_s,
        "resampled": {"method": method, "from_samples": len(dataset), "jitter_percent": info.jitter_percent},
    }
    return Dataset(grid, v, y, columns, meta, dataset.path, dataset.input_column), info


def split_at_gaps(dataset: Dataset, gap_steps: float = GAP_STEPS, min_samples: int = 20) -> list[Dataset]:
    """Cut a record at every gap longer than ``gap_steps`` median steps.

    Pieces shorter than ``min_samples`` are dropped.
    """
    _check_increasing(dataset)
    info = sampling_of(dataset.t_s, gap_steps)
    cuts = [0, *(row - 1 for row, _ in info.gaps), len(dataset)]
    pieces = []
    for i, (a, b) in enumerate(itertools.pairwise(cuts)):
        if b - a < min_samples:
            continue
        name = f"{_stem(dataset)}_part{i + 1}"
        meta = {k: v for k, v in dataset.meta.items() if k != "dt_s"}
        pieces.append(_slice(dataset, a, b, {**meta, "name": name}))
    if not pieces:
        raise IdentificationError(
            f"{dataset.label}: no piece between its {len(info.gaps)} gap(s) has {min_samples} samples"
        )
    return pieces


def split_record(dataset: Dataset, fraction: float) -> tuple[Dataset, Dataset]:
    """The first ``fraction`` of a record for estimation, the rest for validation."""
    if not 0.1 <= fraction <= 0.9:
        raise ConfigError(f"--split {fraction!r}: expected a fraction of the record between 0.1 and 0.9")
    k = round(len(dataset) * fraction)
    stem = _stem(dataset)
    meta = dict(dataset.meta)
    return (
        _slice(dataset, 0, k, {**meta, "name": f"{stem}[:{k}]", "split": "estimation"}),
        _slice(
            dataset, k, len(dataset), {**meta, "name": f"{stem}[{k}:]", "split": "validation", "split_at": k}
        ),
    )


def starts_at_rest(temperature: np.ndarray, window: int | None = None) -> bool:
    """Whether a record starts in steady state (``initial_state: auto`` then means ``steady``).

    The drift of a straight line fitted to the first samples (about 2 % of
    the record, at least 10) is compared with the noise around that line and
    with the record's range: at rest, the drift over the window is below
    three noise standard deviations plus 1 % of the range.
    """
    y = np.asarray(temperature, dtype=float)
    k = window or max(10, min(len(y) // 50, 200))
    k = min(k, len(y))
    x = np.arange(k, dtype=float)
    slope, offset = np.polyfit(x, y[:k], 1)
    noise = float(np.std(y[:k] - (slope * x + offset)))
    drift = abs(float(slope)) * k
    return drift <= 3.0 * noise + 0.01 * float(np.ptp(y))


def read_record(
    path: str | Path,
    time_column: str | None = None,
    input_column: str | None = None,
    output_column: str | None = None,
    dt_s: float | None = None,
    units: Mapping[str, str] | None = None,
) -> Dataset:
    """Read a CSV record, with foreign column names mapped onto ours.

    Parameters
    ----------
    path
        CSV with a header row (``,``, ``;`` or tab separated).
    time_column, input_column, output_column
        Header names of time (s), heater input and measured output; ``None``:
        ours (``t_s``, ``voltage_v``, ``temperature_c``).
    dt_s
        Sample time when the file has no time column (then ``time_column`` must be ``None``
        and the file may lack ``t_s``).
    units
        ``{"input": "%", "output": "degF"}`` overrides of the sidecar's
        ``input_unit`` / ``output_unit``.

    Raises
    ------
    ConfigError
        Naming file, column and line of the first problem.
    """
    path = Path(path)
    foreign = time_column or input_column or output_column or dt_s is not None
    if not foreign:
        d = read_dataset(path)
        return d if not units else _with_meta(d, _unit_meta(units))
    if dt_s is not None and time_column is not None:
        raise ConfigError(f"{path}: give --time-column or --dt, not both")
    if dt_s is not None and not (math.isfinite(dt_s) and dt_s > 0):
        raise ConfigError(f"--dt {dt_s!r}: expected a sample time in s > 0")
    header, values = _read_table(path)
    wanted = {
        "time": time_column or ("t_s" if dt_s is None else None),
        "input": input_column or "voltage_v",
        "output": output_column or "temperature_c",
    }
    flags = {"time": "--time-column", "input": "--input-column", "output": "--output-column"}
    for (r1, n1), (r2, n2) in itertools.combinations(wanted.items(), 2):
        if n1 is not None and n1 == n2:  # e.g. the heater fitted as its own response
            raise ConfigError(
                f"{path}: {flags[r2]} {n2!r} is the same column as {flags[r1]} {n1!r}; "
                f"name the {r2} column of the file"
            )
    picked: dict[str, np.ndarray] = {}
    for role, name in wanted.items():
        if name is None:
            continue
        if name not in header:
            raise ConfigError(
                f"{path}: {flags[role]} {name!r} is not a column; the header has {', '.join(header)}"
                + ("; without a time column give --dt" if role == "time" else "")
            )
        picked[role] = values[:, header.index(name)]
    t = picked["time"] if "time" in picked else np.arange(values.shape[0]) * float(dt_s)
    used = {n for n in wanted.values() if n}
    extra = {h: values[:, j] for j, h in enumerate(header) if h not in used and h not in REQUIRED_COLUMNS}
    side = sidecar_path(path)
    meta = dict(load_yaml(side)) if side.exists() else {}
    meta["columns_from"] = {k: v for k, v in wanted.items() if v}
    if dt_s is not None:
        meta["dt_s"] = float(dt_s)
    meta.update(_unit_meta(units or {}))
    return Dataset(t, picked["input"], picked["output"], extra, meta, path)


# -- helpers ---------------------------------------------------------------------
def _read_table(path: Path) -> tuple[list[str], np.ndarray]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(f"{path}: dataset file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read dataset ({exc.strerror})") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{path}: empty file; expected a header row")
    delimiter = max((",", ";", "\t"), key=lines[0].count)
    rows = list(csv.reader(lines, delimiter=delimiter))
    header = [h.strip() for h in rows[0]]
    return header, numeric_rows(path, header, rows[1:], line="data line")


def _interval_mean(t: np.ndarray, v: np.ndarray, grid: np.ndarray, dt: float) -> np.ndarray:
    """Mean of the held input ``v`` (``v_k`` over ``[t_k, t_{k+1})``) over each grid step ``[g_j, g_j + dt)``.

    The held input's integral is piecewise linear, so this is exact; it keeps
    the heat delivered in every step, where picking one sample would move each
    input change by up to a step (on average half a step late: a bias towards
    slower dynamics).
    """
    t_end = np.append(t, max(t[-1], grid[-1]) + dt)
    cumulative = np.concatenate([[0.0], np.cumsum(v * np.diff(t_end))])
    area = np.interp(grid + dt, t_end, cumulative) - np.interp(grid, t_end, cumulative)
    return area / dt


def _unit_meta(units: Mapping[str, str]) -> dict[str, str]:
    return {f"{k}_unit": str(v) for k, v in units.items() if v}


def _with_meta(d: Dataset, extra: Mapping[str, Any]) -> Dataset:
    meta = {**dict(d.meta), **extra}
    return Dataset(d.t_s, d.voltage_v, d.temperature_c, dict(d.columns), meta, d.path, d.input_column)


def _stem(d: Dataset) -> str:
    return d.path.stem if d.path else str(d.meta.get("name", "record"))


def _slice(d: Dataset, a: int, b: int, meta: Mapping[str, Any]) -> Dataset:
    cols = {k: c[a:b] for k, c in d.columns.items()}
    # a named slice: the path goes, so messages use the name (the file is in the metadata)
    meta = {**dict(meta), **({"file": str(d.path)} if d.path else {})}
    meta["first_row"] = int(d.meta.get("first_row", 0)) + a  # messages count rows in the file
    return Dataset(d.t_s[a:b], d.voltage_v[a:b], d.temperature_c[a:b], cols, meta, None, d.input_column)


def _check_increasing(d: Dataset) -> None:
    if len(d) < 2:
        raise IdentificationError(f"{d.label}: {len(d)} sample(s); need at least 2")
    steps = np.diff(d.t_s)
    if np.any(~np.isfinite(steps)) or np.any(steps <= 0):
        k = int(np.flatnonzero(~(steps > 0))[0])
        raise IdentificationError(
            f"{d.label}: time does not increase at data row {k + 2}: t_s = {d.t_s[k]:g} then {d.t_s[k + 1]:g}"
        )

"""Replay a measured TCLab record's heater inputs through a model and score its T1 against the measured T1.

Two models take the same inputs from the same start: our energy balance
(:class:`~thermo_casadi.board.tclab_plant.TCLabPlant`, noise-free, the
sketch's 8-bit PWM) and the ``tclab`` package's ``TCLabModel`` equations
(tclab 1.0.0, ``tclab/tclab.py``: Euler steps of 0.2 s, integrated here
from the formulas in its source, not by importing it). Each starts with
every heater and sensor node at the record's first T1 / T2 and the
ambient at their mean; between two rows the row's Q1 / Q2 are held.

A record is a CSV file with the columns ``time_s, Q1, Q2, T1, T2``
(heater % and C; lines starting with ``#`` say where it comes from).
``scripts/tclab_fidelity.py`` prints the comparison; ``tests/data/tclab/``
holds the records and docs/tclab.md the table.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError
from .tclab_plant import TCLabParams, TCLabPlant

#: The columns a record must have.
COLUMNS = ("time_s", "Q1", "Q2", "T1", "T2")
#: ``TCLabModel``'s Euler step, s (``maxstep`` in its source).
TCLAB_MODEL_STEP_S = 0.2


@dataclass(frozen=True)
class TCLabRecord:
    """One measured TCLab run: heater inputs and the two temperatures, row by row.

    Parameters
    ----------
    name
        The file's stem.
    source
        The file's ``#`` lines (where the record comes from).
    time_s, q1, q2, t1, t2
        The rows' time (s), heater commands (%) and readings (C).
    """

    name: str
    source: str
    time_s: tuple[float, ...]
    q1: tuple[float, ...]
    q2: tuple[float, ...]
    t1: tuple[float, ...]
    t2: tuple[float, ...]

    @property
    def ambient_c(self) -> float:
        """The room the replay assumes: the mean of the first T1 and T2, C."""
        return 0.5 * (self.t1[0] + self.t2[0])


def load_record(path: str | Path) -> TCLabRecord:
    """Read a TCLab record CSV (``time_s, Q1, Q2, T1, T2``; ``#`` lines are its source note).

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    TCLabRecord

    Raises
    ------
    ConfigError
        A missing column, a value that is not a number, heater % outside 0..100, times not
        increasing, or fewer than two rows (file, column, row and value named).
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the TCLab record ({exc.strerror})") from exc
    source = "\n".join(ln[1:].strip() for ln in lines if ln.startswith("#"))
    reader = csv.DictReader(ln for ln in lines if ln.strip() and not ln.startswith("#"))
    missing = [c for c in COLUMNS if c not in (reader.fieldnames or ())]
    if missing:
        raise ConfigError(f"{path}: column {missing[0]!r} missing; a TCLab record has {', '.join(COLUMNS)}")
    cols: dict[str, list[float]] = {c: [] for c in COLUMNS}
    for row_no, row in enumerate(reader, start=2):
        for c in COLUMNS:
            text = row[c]
            try:
                value = float(text)
            except (TypeError, ValueError):
                raise ConfigError(f"{path}: row {row_no}, column {c!r}: {text!r} is not a number") from None
            if not math.isfinite(value) or (c in ("Q1", "Q2") and not 0.0 <= value <= 100.0):
                allowed = "a heater % in 0..100" if c in ("Q1", "Q2") else "a finite number"
                raise ConfigError(f"{path}: row {row_no}, column {c!r}: {text!r}; allowed: {allowed}")
            cols[c].append(value)
    t = cols["time_s"]
    if len(t) < 2:
        raise ConfigError(f"{path}: {len(t)} data row(s); a TCLab record needs at least 2")
    for k in range(1, len(t)):
        if t[k] <= t[k - 1]:
            raise ConfigError(f"{path}: column 'time_s': {t[k]} after {t[k - 1]}; times must increase")
    return TCLabRecord(
        path.stem,
        source,
        tuple(t),
        tuple(cols["Q1"]),
        tuple(cols["Q2"]),
        tuple(cols["T1"]),
        tuple(cols["T2"]),
    )


def replay_ours(record: TCLabRecord, params: TCLabParams | None = None) -> list[float]:
    """Our energy balance's T1 (noise-free, before the ADC) at each row of ``record``.

    Parameters
    ----------
    record
        The inputs and the start.
    params
        The plant's numbers (default: ``TCLabParams()``, as ``configs/plants/tclab.yaml``);
        its ``ambient_c`` is replaced by the record's.

    Returns
    -------
    list of float
        T1 in C, one per row.
    """
    return replay_ours_both(record, params)[0]


def replay_ours_both(
    record: TCLabRecord, params: TCLabParams | None = None
) -> tuple[list[float], list[float]]:
    """Our energy balance's T1 and T2 at each row of ``record`` (as :func:`replay_ours`)."""
    params = (params or TCLabParams()).replace(ambient_c=record.ambient_c)
    plant = TCLabPlant(params)
    plant.state = [record.t1[0], record.t2[0], record.t1[0], record.t2[0]]
    t1, t2 = [record.t1[0]], [record.t2[0]]
    for k in range(len(record.time_s) - 1):
        # the sketch's analogWrite(pin, Q * P / 100): an integer duty of 255
        pwm1 = int(record.q1[k] * params.pwm_ref1 / 100.0)
        pwm2 = int(record.q2[k] * params.pwm_ref2 / 100.0)
        plant.step(pwm1, pwm2, record.time_s[k + 1] - record.time_s[k])
        t1.append(plant.sensor_c[0])
        t2.append(plant.sensor_c[1])
    return t1, t2


def replay_tclab_model(record: TCLabRecord, p1: float = 200.0, p2: float = 100.0) -> list[float]:
    """``TCLabModel``'s T1 (its equations, noise-free, before its quantisation) at each row of ``record``.

    Parameters
    ----------
    record
        The inputs and the start (its ambient replaces the model's fixed 21 C).
    p1, p2
        The PWM limits (``TCLabModel``'s defaults 200 and 100).

    Returns
    -------
    list of float
        T1 in C, one per row.
    """
    ta = record.ambient_c
    h1, h2, s1 = record.t1[0], record.t2[0], record.t1[0]
    out = [s1]
    for k in range(len(record.time_s) - 1):
        q1, q2 = record.q1[k], record.q2[k]
        left = record.time_s[k + 1] - record.time_s[k]
        while left > 1e-12:
            dt = min(TCLAB_MODEL_STEP_S, left)
            d12 = h1 - h2
            dh1 = p1 * q1 / 5720 + (ta - h1) / 20 - d12 / 100
            dh2 = p2 * q2 / 5720 + (ta - h2) / 20 + d12 / 100
            s1 += dt * (h1 - s1) / 140
            h1 += dt * dh1
            h2 += dt * dh2
            left -= dt
        out.append(s1)
    return out


@dataclass(frozen=True)
class Score:
    """How well a model's T1 tracks a record's.

    Parameters
    ----------
    rmse_c
        Root-mean-square error over the rows, C.
    max_c
        Largest absolute error, C.
    """

    rmse_c: float
    max_c: float


def score(predicted: list[float], measured: tuple[float, ...] | list[float]) -> Score:
    """RMSE and largest absolute error of ``predicted`` against ``measured`` (same length)."""
    if len(predicted) != len(measured):
        raise ValueError(f"{len(predicted)} predictions for {len(measured)} measurements")
    err = [p - m for p, m in zip(predicted, measured, strict=True)]
    return Score(math.sqrt(sum(e * e for e in err) / len(err)), max(abs(e) for e in err))

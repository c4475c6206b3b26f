"""Reading a run's ``log.csv`` back: numeric columns as arrays, step names as text."""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..channels import column_unit
from ..errors import ConfigError

TEXT_COLUMNS = ("step_name", "record")
#: Besides these, a run log has its board's input column (:func:`input_column`).
REQUIRED = ("t_s", "setpoint_c", "temperature_c")


def input_column(columns: Mapping[str, Any] | Sequence[str]) -> str:
    """The applied-input column of a run log: ``voltage_v`` (the DAQ board), else the board's.

    The loop writes the input right after ``temperature_c`` and the command
    (``command_<unit>``) after it (``runtime.loop.log_columns``), so a log
    names its own input: ``heater1_pct`` on a TCLab.

    Raises
    ------
    ConfigError
        Neither ``voltage_v`` nor a ``<name>_<unit>, command_<unit>`` pair after ``temperature_c``.
    """
    names = list(columns)
    if "voltage_v" in names:
        return "voltage_v"
    if "temperature_c" in names:
        j = names.index("temperature_c") + 1
        if j + 1 < len(names) and names[j + 1].startswith("command_") and names[j].endswith(names[j + 1][7:]):
            return names[j]
    raise ConfigError(
        "not a run log: no input column (voltage_v, or <name>_<unit> and command_<unit> after temperature_c)"
    )


def input_label(column: str) -> tuple[str, str]:
    """``(name, unit)`` of an input column: ``voltage_v`` -> ``(voltage, V)``, ``t2_c`` -> ``C``."""
    name, _, suffix = column.rpartition("_")
    return name, column_unit(column, suffix)


def _num(cell: str) -> float:
    return math.nan if cell == "" else float(cell)


def read_run_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a run log written by the control loop.

    Returns
    -------
    dict
        Column name -> array (float for numbers, object for ``step_name`` and ``record``).

    Raises
    ------
    ConfigError
        If the file is missing, lacks a required column or has a bad cell.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            rows = list(reader)
    except FileNotFoundError:
        raise ConfigError(f"{path}: run log not found") from None
    if header is None:
        raise ConfigError(f"{path}: empty run log")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ConfigError(f"{path}: not a run log: missing column(s) {', '.join(missing)}")
    try:
        input_column(header)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        cells = [r[j] if j < len(r) else "" for r in rows]
        if name in TEXT_COLUMNS:
            cols[name] = np.array(cells, dtype=object)
            continue
        try:
            cols[name] = np.array([_num(c) for c in cells], dtype=float)
        except ValueError:
            bad = next(i for i, c in enumerate(cells) if not _is_number(c))
            raise ConfigError(
                f"{path}: line {bad + 2}, column {name!r} = {cells[bad]!r}: expected a number"
            ) from None
    return cols


def _is_number(cell: str) -> bool:
    try:
        _num(cell)
    except ValueError:
        return False
    return True


def control_samples(log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The rows the controller acted on: without the trip sample and the final heater-off row.

    Those two rows (``record`` not empty) are the record of how the run ended;
    metrics and plots describe control, so they leave them out. A log
    without a ``record`` column is returned as it is.
    """
    if "record" not in log:
        return log
    keep = np.array([not r for r in log["record"]], dtype=bool)
    return {name: col[keep] for name, col in log.items()}

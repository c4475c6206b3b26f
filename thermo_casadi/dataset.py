"""Datasets: logged experiments as a CSV file plus a YAML sidecar.

The CSV has a header row and at least ``t_s``, the input and
``temperature_c``; optional columns (``setpoint_c, adc_code, dac_code, fan``
and any others) are kept by name. The input is ``voltage_v`` (the DAQ
board's heater volts) unless the sidecar names another column
(``input_column: heater1_pct``, ``input_unit: '%'``: a TCLab's heater 1); the
:class:`Dataset` holds it as ``voltage_v`` whatever its name and unit. The
sidecar ``<name>.yaml`` next to ``<name>.csv`` holds the metadata: sample
time, board, plant, fan policy, software version, ...
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .config import load_yaml
from .deprecation import warn_user_renamed
from .errors import ConfigError
from .safepath import write_atomic
from .serialize import write_yaml

REQUIRED_COLUMNS = ("t_s", "voltage_v", "temperature_c")
#: Physically possible values of the required columns; beyond them a cell is a unit or typing error.
PLAUSIBLE = {
    "t_s": (-1e9, 1e9),
    "voltage_v": (-1e3, 1e3),
    "temperature_c": (-273.15, 1e4),
}
#: Longest piece of a bad cell repeated in a message (a binary file must not flood the terminal).
MAX_CELL_SHOWN = 40
#: Old column names, read under the new name with a warning (``docs/file-formats.md``).
RENAMED_COLUMNS = {"voltage_cmd_v": "command_v"}


@dataclass(frozen=True)
class Dataset:
    """One experiment: time, heater voltage, temperature and optional columns.

    Parameters
    ----------
    t_s, voltage_v, temperature_c
        Equal-length 1-D arrays (s, the input in its unit -- V on the DAQ board --, C).
    columns
        Further named columns of the same length (e.g. ``setpoint_c``).
    meta
        Metadata written to the YAML sidecar.
    path
        Where the dataset was read from, if anywhere (used in messages).
    input_column
        The input's column in the CSV: ``voltage_v``, or a board's (``heater1_pct``).
    """

    t_s: np.ndarray
    voltage_v: np.ndarray
    temperature_c: np.ndarray
    columns: Mapping[str, np.ndarray] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    path: Path | None = None
    input_column: str = "voltage_v"

    def __post_init__(self) -> None:
        arrays = {k: np.asarray(getattr(self, k), dtype=float).ravel() for k in REQUIRED_COLUMNS}
        n = arrays["t_s"].size
        extra = {k: np.asarray(v, dtype=float).ravel() for k, v in self.columns.items()}
        for name, arr in {**arrays, **extra}.items():
            if arr.size != n:
                raise ConfigError(f"{self.label}: column {name!r} has {arr.size} values, t_s has {n}")
            arr.setflags(write=False)
        for k, arr in arrays.items():
            object.__setattr__(self, k, arr)
        object.__setattr__(self, "columns", MappingProxyType(extra))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def label(self) -> str:
        """The file name, or ``<dataset>`` for one built in memory."""
        return str(self.path) if self.path else "<dataset>"

    def __len__(self) -> int:
        return int(self.t_s.size)

    @property
    def dt_s(self) -> float:
        """Sample time: the sidecar's ``dt_s`` or else the median time step."""
        if "dt_s" in self.meta:
            return float(self.meta["dt_s"])
        if len(self) < 2:
            return math.nan
        return float(np.median(np.diff(self.t_s)))

    def column(self, name: str) -> np.ndarray:
        """Any column by name, required or optional (the input by its own name, or as ``voltage_v``)."""
        if name == self.input_column:
            return self.voltage_v
        if name in REQUIRED_COLUMNS:
            return getattr(self, name)
        try:
            return self.columns[name]
        except KeyError:
            raise ConfigError(
                f"{self.label}: no column {name!r}; columns: {', '.join(self.column_names)}"
            ) from None

    @property
    def column_names(self) -> tuple[str, ...]:
        """All column names, required ones first (the input under its own name)."""
        return ("t_s", self.input_column, "temperature_c", *self.columns)


def sidecar_path(csv_path: str | Path) -> Path:
    """``a/b.csv -> a/b.yaml``."""
    return Path(csv_path).with_suffix(".yaml")


def write_dataset(dataset: Dataset, path: str | Path) -> Path:
    """Write ``dataset`` to ``path`` (CSV) and its sidecar YAML; return the CSV path."""
    path = Path(path)
    names = dataset.column_names
    data = np.column_stack([dataset.column(n) for n in names]) if len(dataset) else []
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(names)
    for row in data:
        writer.writerow([f"{x:.10g}" for x in row])
    write_atomic(path, text.getvalue())  # CSV and sidecar: atomic, never through a planted link
    meta = dict(dataset.meta)
    if dataset.input_column != "voltage_v":  # a DAQ dataset's sidecar stays as it was
        meta.setdefault("input_column", dataset.input_column)
    meta.setdefault("columns", list(names))
    meta.setdefault("samples", len(dataset))
    write_yaml(sidecar_path(path), meta)
    return path


def _shown(cell: str) -> str:
    """A cell as a message shows it: quoted, at most :data:`MAX_CELL_SHOWN` characters."""
    if len(cell) <= MAX_CELL_SHOWN:
        return repr(cell)
    return repr(cell[:MAX_CELL_SHOWN]) + f"... ({len(cell)} characters)"


def numeric_rows(
    path: str | Path, header: list[str], rows: list[list[str]], line: str = "line"
) -> np.ndarray:
    """The cells of a CSV's data rows as floats, shape ``(len(rows), len(header))``.

    Parameters
    ----------
    path
        The file (for messages).
    header
        Column names.
    rows
        The data rows (the header row excluded); row ``i`` is reported as line ``i + 2``.
    line
        How a row is called in messages (``"line"``, ``"data line"``).

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    ConfigError
        A row with another number of fields, or a cell that is not a number
        (naming file, line, column and cell).
    """
    values = np.empty((len(rows), len(header)))
    for i, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ConfigError(f"{path}: {line} {i} has {len(row)} fields, the header has {len(header)}")
        for j, cell in enumerate(row):
            try:
                values[i - 2, j] = float(cell)
            except ValueError:
                raise ConfigError(
                    f"{path}: {line} {i}, column {header[j]!r} = {_shown(cell)}: expected a number"
                ) from None
    return values


def read_dataset(path: str | Path) -> Dataset:
    """Read a dataset CSV (and its sidecar YAML if present).

    Raises
    ------
    ConfigError
        If the file is missing or not text, a required column is absent, or a
        cell is not a number or (in a required column) not a plausible value:
        NaN, infinite, 1e300 (naming the full path, line, column and value).
    """
    path = Path(path).absolute()  # messages name the full path
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise ConfigError(f"{path}: dataset file not found") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: not a text CSV file (byte 0x{exc.object[exc.start]:02x} at offset {exc.start} is not "
            "UTF-8); expected a header row with " + ", ".join(REQUIRED_COLUMNS)
        ) from None
    except csv.Error as exc:
        raise ConfigError(f"{path}: not a CSV file ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read dataset ({exc.strerror})") from None
    if not rows:
        raise ConfigError(f"{path}: empty file; expected a header row with {', '.join(REQUIRED_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    for j, name in enumerate(header):
        if name in RENAMED_COLUMNS and RENAMED_COLUMNS[name] not in header:
            warn_user_renamed(f"column {name}", RENAMED_COLUMNS[name], where=str(path))
            header[j] = RENAMED_COLUMNS[name]
    side = sidecar_path(path)
    meta = load_yaml(side) if side.exists() else {}
    input_column = str(meta.get("input_column", "voltage_v"))
    required = ("t_s", input_column, "temperature_c")
    missing = [c for c in required if c not in header]
    if missing and input_column != "voltage_v":
        raise ConfigError(
            f"{path}: missing column(s) {', '.join(missing)}; the sidecar's input_column is "
            f"{input_column!r}; the header has {_shown(', '.join(header)) if header else 'nothing'}"
        )
    if missing:
        raise ConfigError(
            f"{path}: missing column(s) {', '.join(missing)}; the header has "
            f"{_shown(', '.join(header)) if header else 'nothing'}; required: {', '.join(REQUIRED_COLUMNS)} "
            "(identify reads a file with other names with --time-column (or --dt), --input-column "
            "and --output-column)"
        )
    values = numeric_rows(path, header, rows[1:])
    for name in required:
        col = values[:, header.index(name)]
        low, high = PLAUSIBLE.get(name, PLAUSIBLE["voltage_v"])
        # NaN (a sensor fault, a gap) is data and stays for the fit to report; inf and 1e300 are not
        bad = np.flatnonzero(~((col >= low) & (col <= high)) & ~np.isnan(col))
        if bad.size:
            k = int(bad[0])
            raise ConfigError(
                f"{path}: line {k + 2}, column {name!r} = {rows[k + 1][header.index(name)].strip()}: "
                f"expected a number in {low:g} .. {high:g} or nan ({bad.size} such value(s) in the column)"
            )
    cols = {name: values[:, j] for j, name in enumerate(header)}
    return Dataset(
        t_s=cols.pop("t_s"),
        voltage_v=cols.pop(input_column),
        temperature_c=cols.pop("temperature_c"),
        columns=cols,
        meta=meta,
        path=path,
        input_column=input_column,
    )

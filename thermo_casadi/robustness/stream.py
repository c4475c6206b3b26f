"""Per-chip records streamed to ``samples.jsonl`` as chunks arrive, and read back a line at a time.

A study never holds its chips' records: each chunk's records are encoded as
JSON lines (one chip a line, in chip order; :func:`encode_records`, on the
worker that ran the chunk) and the client appends that text to a staged file
that is renamed to ``samples.jsonl`` when the study ends, interrupted or not
(:class:`~thermo_casadi.safepath.StagedFile`). The report is built from that
file in one pass (:func:`tally_samples`): the figures' values as float
arrays (8 bytes per chip and figure) and the worst few chips, so memory
grows by tens of bytes per chip, not by a record.
"""

from __future__ import annotations

import heapq
import json
from array import array
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..safepath import StagedFile
from ..serialize import to_plain
from .evaluate import Spec

#: The streamed records' file in a study's folder.
SAMPLES_NAME = "samples.jsonl"
#: Figures kept as arrays for the summary and the histograms.
TALLIED = ("overshoot_c", "hold_error_c", "hold_error_min_time_c", "settling_ratio", "cycle_time_s")


def encode_records(records: list[dict[str, Any]]) -> str:
    """``records`` as ``samples.jsonl`` lines: one compact JSON object a line, each ending in a newline."""
    return "".join(json.dumps(to_plain(r), separators=(",", ":")) + "\n" for r in records)


class SampleWriter:
    """``samples.jsonl`` written a chunk at a time (staged; renamed into place by :meth:`finish`).

    Parameters
    ----------
    path
        The file.
    """

    def __init__(self, path: str | Path) -> None:
        self._file = StagedFile(path)
        self.count = 0
        self.in_spec = 0

    def write(self, records: list[dict[str, Any]]) -> None:
        """Append one chunk's records (one JSON line each) and flush them."""
        self.write_lines(encode_records(records), len(records), sum(1 for r in records if r["in_spec"]))

    def write_lines(self, lines: str, count: int, in_spec: int) -> None:
        """Append one chunk's records already encoded (:func:`encode_records`) and flush them.

        Parameters
        ----------
        lines
            The chunk's lines.
        count, in_spec
            Chips in ``lines``, and how many of them are in spec.
        """
        self._file.write(lines)
        self._file.flush()
        self.count += count
        self.in_spec += in_spec

    def finish(self) -> Path:
        """Rename the staged file to its name; returns the path."""
        return self._file.finish()


def read_samples(path: str | Path) -> Iterator[dict[str, Any]]:
    """The records of a ``samples.jsonl``, one at a time.

    Raises
    ------
    ConfigError
        A line that is not a JSON record (naming the file and line).
    """
    with Path(path).open(encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            try:
                record = json.loads(line)
            except ValueError as exc:
                raise ConfigError(f"{path}: line {n}: not a JSON record ({exc.args[0][:60]})") from None
            if not isinstance(record, dict) or "index" not in record:
                raise ConfigError(f"{path}: line {n}: expected a chip record with an 'index'")
            yield record


def ranking_key(record: dict[str, Any], spec: Spec) -> float:
    """How bad a chip is: out of spec first, then its worst figure relative to the spec."""
    over = (record["overshoot_c"] or 0.0) / max(spec.max_overshoot_c, 1e-9)
    hold = (record["hold_error_c"] if record["hold_error_c"] is not None else 1e9) / max(
        spec.max_hold_error_c, 1e-9
    )
    return (0.0 if record["in_spec"] else 1e6) + max(over, hold)


@dataclass
class Tally:
    """What the report needs of every chip, gathered in one pass over ``samples.jsonl``.

    Attributes
    ----------
    values
        Figure -> its values over the chips that have it.
    count, in_spec, tripped
        Chips, chips in spec, chips an interlock stopped.
    worst
        The worst chips' records, worst first.
    """

    values: dict[str, np.ndarray] = field(default_factory=dict)
    count: int = 0
    in_spec: int = 0
    tripped: int = 0
    worst: list[dict[str, Any]] = field(default_factory=list)


def tally_samples(path: str | Path, spec: Spec, keep_worst: int = 5) -> Tally:
    """Read ``samples.jsonl`` once: the figures as arrays, the counts and the ``keep_worst`` worst chips.

    Parameters
    ----------
    path
        The streamed file.
    spec
        Ranks the chips (:func:`ranking_key`).
    keep_worst
        Worst chips kept.

    Returns
    -------
    Tally
    """
    columns = {k: array("d") for k in TALLIED}
    tally = Tally()
    heap: list[tuple[float, int, dict[str, Any]]] = []  # the worst so far; ties: the lower index wins
    for record in read_samples(path):
        tally.count += 1
        tally.in_spec += bool(record["in_spec"])
        tally.tripped += record["status"] != "completed"
        for key, column in columns.items():
            if record.get(key) is not None:
                column.append(record[key])
        item = (ranking_key(record, spec), -record["index"], record)
        if len(heap) < keep_worst:
            heapq.heappush(heap, item)
        elif item[:2] > heap[0][:2]:
            heapq.heapreplace(heap, item)
    tally.values = {k: np.frombuffer(v, dtype=float) if len(v) else np.zeros(0) for k, v in columns.items()}
    tally.worst = [r for _, _, r in sorted(heap, key=lambda t: t[:2], reverse=True)]
    return tally

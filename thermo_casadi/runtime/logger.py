"""Crash-safe run logs: a CSV of samples and a JSON-lines file of events.

Rows are buffered in memory and written as whole lines, then flushed and
``fsync``-ed at least every ``flush_interval_s`` of wall time: a crash loses at
most that much, and never leaves a half-written row in the file. In a
real-time run the ``fsync`` (tens of ms on a busy disk) is done by a helper
thread, so it never holds up a sample.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..serialize import to_plain

#: SCHED_FIFO priority of the real-time log's fsync thread (below the loop's 50 and the board's 49).
SYNC_THREAD_PRIORITY = 48


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.10g}"
    if value is None:
        return ""
    text = str(value)
    if any(c in text for c in ',"\n'):
        text = '"' + text.replace('"', '""') + '"'
    return text


class CsvLog:
    """Append-only CSV with periodic durable flushes.

    Parameters
    ----------
    path
        File to create (parent folders are created; an existing file is replaced).
    columns
        Header names; every row must have as many values.
    flush_interval_s
        Longest time rows stay only in memory.
    wall_clock
        Time source for the flush interval (wall time even in lock-step runs).
    sync_in_background
        ``fsync`` in a helper thread (the real-time loop); the rows are still
        written whole at each flush, and :meth:`close` syncs before it returns.
    """

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[str],
        flush_interval_s: float = 1.0,
        wall_clock: Callable[[], float] = time.monotonic,
        sync_in_background: bool = False,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        self.flush_interval_s = flush_interval_s
        self._clock = wall_clock
        self._fh = self.path.open("w", encoding="utf-8", newline="")
        self._pending: list[str] = []
        self._last_flush = self._clock()
        self.rows_written = 0
        self._sync_wanted = threading.Event()
        self._closing = False
        self._syncer: threading.Thread | None = None
        if sync_in_background:
            self._syncer = threading.Thread(target=self._sync_loop, name="log-fsync", daemon=True)
            self._syncer.start()
        self._fh.write(",".join(self.columns) + "\n")
        self.flush()

    def write(self, row: Sequence[Any]) -> None:
        """Queue one row; flushes to disk when the interval has passed."""
        if len(row) != len(self.columns):
            raise ValueError(f"row has {len(row)} values, the log has {len(self.columns)} columns")
        self._pending.append(",".join(_cell(v) for v in row) + "\n")
        if self._clock() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Write queued rows as whole lines and make them durable."""
        if self._fh.closed:
            return
        if self._pending:
            self._fh.write("".join(self._pending))
            self.rows_written += len(self._pending)
            self._pending.clear()
        self._fh.flush()
        if self._syncer is not None:
            self._sync_wanted.set()
        else:
            os.fsync(self._fh.fileno())
        self._last_flush = self._clock()

    def _sync_loop(self) -> None:
        # it takes the GIL between fsyncs: descheduled then by a busy machine, an ordinary thread
        # would hold up the real-time loop, so it runs at FIFO too where that is permitted
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(SYNC_THREAD_PRIORITY))
        while True:
            self._sync_wanted.wait()
            self._sync_wanted.clear()
            if self._closing:
                return
            try:
                os.fsync(self._fh.fileno())
            except (OSError, ValueError):  # closed meanwhile: close() synced it
                return

    def close(self) -> None:
        """Flush, sync and close (idempotent)."""
        if self._fh.closed:
            return
        if self._syncer is not None:
            self._closing = True
            self._sync_wanted.set()
            self._syncer.join()
            self._syncer = None
        self.flush()  # inline: the file is durable when close returns
        self._fh.close()

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class EventLog:
    """Events (start, step changes, trips, overruns, retries) as JSON lines, flushed at once."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("w", encoding="utf-8")
        self.events: list[dict[str, Any]] = []

    def log(self, kind: str, t_s: float, **fields: Any) -> dict[str, Any]:
        """Record an event of ``kind`` at run time ``t_s``; returns it."""
        event = {"t_s": round(float(t_s), 6), "event": kind, **to_plain(fields)}
        self.events.append(event)
        if not self._fh.closed:
            self._fh.write(json.dumps(event) + "\n")
            self._fh.flush()
        return event

    def close(self) -> None:
        """Close the file (idempotent)."""
        if not self._fh.closed:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()

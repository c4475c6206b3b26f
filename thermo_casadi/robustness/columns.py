"""The columns of a batch's logs: ``log.csv``'s numeric ones (the C loop writes them in this order)."""

from __future__ import annotations

from ..runtime.loop import LOG_COLUMNS

#: Text columns of ``log.csv`` a batch does not keep (and ``stage`` / ``cycle``, which ``step`` implies).
NOT_IN_BATCH = ("stage", "cycle", "step_name", "flags", "late_ms", "record")
#: Columns of a chip's log: ``log.csv``'s numeric ones, in its order (``c/batch_loop.c``'s ``L_*``).
BATCH_COLUMNS = tuple(name for name in LOG_COLUMNS if name not in NOT_IN_BATCH)

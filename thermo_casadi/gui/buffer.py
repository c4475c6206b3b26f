"""A thread-safe ring buffer between the control loop and the GUI.

The loop appends one sample per period under a lock held for a few
microseconds (no allocation, no plotting); the GUI copies a window out at
its own pace. Neither ever waits on the other for longer than one copy.
"""

from __future__ import annotations

import threading

import numpy as np

FIELDS = ("t_s", "setpoint_c", "temperature_c", "voltage_v", "q")


class LiveBuffer:
    """Fixed-capacity ring buffer of the last ``capacity`` samples.

    Parameters
    ----------
    capacity
        Samples kept (default: 20 minutes at 55 ms).
    """

    def __init__(self, capacity: int = 22_000) -> None:
        self.capacity = capacity
        self._data = np.full((len(FIELDS), capacity), np.nan)
        self._count = 0
        self._lock = threading.Lock()

    def append(self, t_s: float, setpoint_c: float, temperature_c: float, voltage_v: float, q: float) -> None:
        """Add one sample (called from the loop thread)."""
        with self._lock:
            i = self._count % self.capacity
            self._data[:, i] = (t_s, setpoint_c, temperature_c, voltage_v, q)
            self._count += 1

    @property
    def count(self) -> int:
        """Samples appended so far (including those overwritten)."""
        return self._count

    def clear(self) -> None:
        """Forget everything (a new run)."""
        with self._lock:
            self._data[:] = np.nan
            self._count = 0

    def window(self, span_s: float | None = None) -> dict[str, np.ndarray]:
        """Copy of the samples in time order, the last ``span_s`` seconds only if given."""
        with self._lock:
            n = min(self._count, self.capacity)
            start = self._count - n
            idx = (np.arange(start, self._count) % self.capacity) if n else np.arange(0)
            data = self._data[:, idx].copy()
        out = dict(zip(FIELDS, data, strict=True))
        if span_s is not None and n:
            keep = out["t_s"] >= out["t_s"][-1] - span_s
            out = {k: v[keep] for k, v in out.items()}
        return out

    def latest(self) -> dict[str, float] | None:
        """The last sample, or ``None`` before the first."""
        with self._lock:
            if self._count == 0:
                return None
            col = self._data[:, (self._count - 1) % self.capacity]
            return {k: float(v) for k, v in zip(FIELDS, col, strict=True)}

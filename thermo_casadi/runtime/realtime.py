"""What a lab PC allows a real-time loop: priority, locked memory, no GC pauses in a sample.

:class:`RealtimeSection` is entered by the thread that runs the loop, for the
length of the run:

* real-time priority for that thread (``SCHED_FIFO``; Linux: ``os.sched_setscheduler``
  on thread 0 = the calling thread), so a busy machine cannot delay its wake-ups;
* all memory locked (``mlockall``), so a page fault never stalls a sample,
  where the memory-lock limit allows it;
* the garbage collector frozen and switched off, collecting only in the
  slack before the next deadline (:meth:`RealtimeSection.collect`, called by
  the clock), so no collection pause falls inside a sample;
* a short GIL switch interval, so a thread holding the GIL (the GUI drawing,
  the simulated board) hands it to the woken loop within 0.5 ms instead of 5 ms.

What is not permitted (an ordinary user without ``CAP_SYS_NICE`` / an
``rtprio`` limit, another OS) is said in one line and the run goes on at
normal priority. Everything is restored on exit.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

#: mlockall flags (Linux, <sys/mman.h>).
MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class RealtimeSettings:
    """What :class:`RealtimeSection` asks for.

    Attributes
    ----------
    priority
        ``SCHED_FIFO`` priority 1..99 for the loop thread (0: leave the priority alone).
    lock_memory
        ``mlockall(MCL_CURRENT | MCL_FUTURE)`` where the memory-lock limit is unlimited.
    manual_gc
        Freeze and disable the garbage collector; collect in the slack between samples.
    switch_interval_s
        ``sys.setswitchinterval`` while the loop runs (``None``: unchanged).
    """

    priority: int = 50
    lock_memory: bool = True
    manual_gc: bool = True
    switch_interval_s: float | None = 0.0005

    def __post_init__(self) -> None:
        if not 0 <= self.priority <= 99:
            raise ValueError(f"priority = {self.priority!r}: expected 0 (unchanged) or 1..99 (SCHED_FIFO)")

    @classmethod
    def off(cls) -> RealtimeSettings:
        """Every measure off: the loop as an ordinary thread (the benchmarks' baseline)."""
        return cls(priority=0, lock_memory=False, manual_gc=False, switch_interval_s=None)


#: What :class:`RealtimeSection` asks for when not told (``scripts/bench_board.py`` swaps in
#: :meth:`RealtimeSettings.off` for its baseline).
DEFAULT_SETTINGS = RealtimeSettings()


class RealtimeSection:
    """Context manager: the calling thread runs real-time until exit.

    Parameters
    ----------
    settings
        What to ask for (default :data:`DEFAULT_SETTINGS`).
    say
        Where the one-line notice goes when something is not permitted
        (default: stderr); ``None`` for silence.

    Attributes
    ----------
    report
        What was granted, for the run's metrics: ``priority``, ``memory_locked``,
        ``manual_gc``, ``notice``; after exit also ``gc_collections`` and the longest
        one, ``gc_max_ms``.
    """

    def __init__(self, settings: RealtimeSettings | None = None, say: Any = "stderr") -> None:
        self.settings = settings or DEFAULT_SETTINGS
        self._say = (lambda line: print(line, file=sys.stderr)) if say == "stderr" else say
        self.report: dict[str, Any] = {}
        self._previous_policy: tuple[int, int] | None = None
        self._locked = False
        self._gc_was_enabled = False
        self._switch: float | None = None
        self._collections = 0
        self._gc_max_s = 0.0

    # -- entering and leaving ----------------------------------------------------
    def __enter__(self) -> RealtimeSection:
        refused: list[str] = []
        priority = self._raise_priority(refused)
        self._locked = self._lock_memory(refused)
        if self.settings.manual_gc:
            self._gc_was_enabled = gc.isenabled()
            gc.collect()
            gc.freeze()  # what exists now is never scanned again during the run
            gc.disable()
        if self.settings.switch_interval_s is not None:
            self._switch = sys.getswitchinterval()
            sys.setswitchinterval(self.settings.switch_interval_s)
        notice = None
        if refused:
            notice = f"thermo-casadi: real-time loop: {'; '.join(refused)}"
            if self._say is not None:
                self._say(notice)
        self.report = {
            "priority": priority,
            "memory_locked": self._locked,
            "manual_gc": self.settings.manual_gc,
            "notice": notice,
        }
        return self

    def __exit__(self, *exc: object) -> None:
        if self._switch is not None:
            sys.setswitchinterval(self._switch)
        if self.settings.manual_gc:
            gc.unfreeze()
            if self._gc_was_enabled:
                gc.enable()
        if self._locked:
            _libc().munlockall()
        if self._previous_policy is not None:
            policy, prio = self._previous_policy
            with contextlib.suppress(OSError):  # dropping priority is always allowed; be safe anyway
                os.sched_setscheduler(0, policy, os.sched_param(prio))
        self.report["gc_collections"] = self._collections
        self.report["gc_max_ms"] = self._gc_max_s * 1e3

    def _raise_priority(self, refused: list[str]) -> str:
        prio = self.settings.priority
        if prio == 0:
            return "unchanged"
        if not hasattr(os, "sched_setscheduler"):
            refused.append("no real-time scheduling on this OS (normal priority)")
            return "normal"
        try:
            previous = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except (PermissionError, OSError) as exc:
            refused.append(
                f"SCHED_FIFO {prio} not permitted ({exc.strerror or exc}; needs CAP_SYS_NICE or an rtprio "
                "limit in /etc/security/limits.conf), normal priority"
            )
            return "normal"
        self._previous_policy = previous
        return f"SCHED_FIFO {prio}"

    def _lock_memory(self, refused: list[str]) -> bool:
        if not self.settings.lock_memory:
            return False
        try:
            import resource

            soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
            unlimited = soft == resource.RLIM_INFINITY
        except (ImportError, OSError, AttributeError):
            refused.append("memory not locked (no mlockall here)")
            return False
        # with a finite limit, MCL_FUTURE could make later allocations fail: only lock when unlimited
        privileged = hasattr(os, "geteuid") and os.geteuid() == 0
        if not (unlimited or privileged):
            refused.append(f"memory not locked (memlock limit {soft // 1024} KiB; set it to unlimited)")
            return False
        libc = _libc()
        if libc is None or libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            err = ctypes.get_errno()
            refused.append(f"memory not locked (mlockall: {os.strerror(err) if err else 'unavailable'})")
            return False
        return True

    # -- between samples -------------------------------------------------------------
    def collect(self) -> None:
        """Collect garbage now (called in the slack before a deadline).

        The youngest generation every time, the middle one every tenth call;
        the oldest is left for the end of the run (it holds what was frozen).
        """
        if not self.settings.manual_gc:
            return
        self._collections += 1
        t0 = time.perf_counter()
        gc.collect(1 if self._collections % 10 == 0 else 0)
        self._gc_max_s = max(self._gc_max_s, time.perf_counter() - t0)


def _libc() -> Any:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        return ctypes.CDLL(name, use_errno=True)
    except OSError:
        return None

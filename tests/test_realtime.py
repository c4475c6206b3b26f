"""What the real-time loop gets from the machine, and its late-start policy (no wall-clock asserts).

How late the loop actually wakes, idle and under load, is measured by
``scripts/bench_board.py`` (section 4), never asserted here.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import threading
from pathlib import Path

import pytest
from fakes import ModelBoard, ProportionalController

from thermo_casadi.runtime.clock import MonotonicClock, SimulatedClock
from thermo_casadi.runtime.logger import CsvLog, EventLog
from thermo_casadi.runtime.loop import LOG_COLUMNS, ControlLoop, SetpointCommand
from thermo_casadi.runtime.realtime import RealtimeSection, RealtimeSettings
from thermo_casadi.runtime.safety import SafetyLimits, SafetyMonitor

DT = 0.055


def test_section_raises_priority_or_says_why_and_restores_everything() -> None:
    lines: list[str] = []
    policy_before = os.sched_getscheduler(0)
    gc_before, switch_before = gc.isenabled(), sys.getswitchinterval()
    with RealtimeSection(say=lines.append) as rt:
        assert not gc.isenabled() and sys.getswitchinterval() == pytest.approx(0.0005)
        if rt.report["priority"] == "SCHED_FIFO 50":
            assert os.sched_getscheduler(0) == os.SCHED_FIFO and os.sched_getparam(0).sched_priority == 50
        else:  # not permitted here: one line says what is missing, and the run goes on
            assert len(lines) == 1 and "not permitted" in lines[0] and "CAP_SYS_NICE" in lines[0]
        rt.collect()
    assert os.sched_getscheduler(0) == policy_before
    assert gc.isenabled() == gc_before and sys.getswitchinterval() == switch_before
    assert rt.report["gc_collections"] == 1


def test_priority_applies_to_the_loop_thread_only() -> None:
    seen: dict[str, int] = {}

    def loop_thread() -> None:
        with RealtimeSection(say=None) as rt:
            seen["granted"] = rt.report["priority"] == "SCHED_FIFO 50"
            seen["inside"] = os.sched_getscheduler(0)

    t = threading.Thread(target=loop_thread)
    t.start()
    t.join()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this (test) thread was never touched
    if seen["granted"]:
        assert seen["inside"] == os.SCHED_FIFO


def test_settings_are_checked() -> None:
    with pytest.raises(ValueError, match=r"priority = 100: expected 0 \(unchanged\) or 1..99"):
        RealtimeSettings(priority=100)
    off = RealtimeSection(RealtimeSettings.off(), say=None)
    policy, enabled, switch = os.sched_getscheduler(0), gc.isenabled(), sys.getswitchinterval()
    with off:
        assert (os.sched_getscheduler(0), gc.isenabled(), sys.getswitchinterval()) == (
            policy,
            enabled,
            switch,
        )
    assert off.report["priority"] == "unchanged" and not off.report["memory_locked"]


class StallingClock(SimulatedClock):
    """A simulated clock whose wake-up for one deadline comes ``stall_s`` late (a busy machine)."""

    def __init__(self, stall_at: float, stall_s: float) -> None:
        super().__init__()
        self.stall_at, self.stall_s = stall_at, stall_s
        self.wakes: list[float] = []

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        if abs(t - self.stall_at) < 1e-9:
            self.advance(self.stall_s)
        self.wakes.append(self.now())


class Hold:
    def update(self, t_s: float, temperature_c: float) -> SetpointCommand | None:
        return None if t_s >= 2.0 else SetpointCommand(60.0, 60.0)


def test_a_late_start_runs_at_once_and_moves_the_grid_instead_of_bunching(tmp_path: Path) -> None:
    k_late, stall = 10, 2.5 * DT  # sample 10 wakes 137.5 ms late: two and a half periods missed
    clock = StallingClock(stall_at=k_late * DT, stall_s=stall)
    loop = ControlLoop(
        ModelBoard(),
        ProportionalController(),
        SafetyMonitor(SafetyLimits(), 3.5, DT),
        clock,
        dt_s=DT,
        realtime=True,
    )
    log, events = CsvLog(tmp_path / "log.csv", LOG_COLUMNS), EventLog(tmp_path / "events.jsonl")
    result = loop.run(Hold(), log, events)
    log.close()
    events.close()
    assert result.status == "completed" and result.timing["overruns"] == 1
    (overrun,) = [e for e in map(json.loads, (tmp_path / "events.jsonl").open()) if e["event"] == "overrun"]
    assert overrun["late_ms"] == pytest.approx(stall * 1e3) and overrun["grid_shift_ms"] == pytest.approx(
        stall * 1e3
    )
    gaps = [b - a for a, b in zip(clock.wakes, clock.wakes[1:], strict=False)]
    # the late sample came 3.5 periods after the one before; the next one a full period after it
    # (catching up on the old grid would have run the next three ~0 and 0.5 periods apart)
    assert gaps[k_late - 2] == pytest.approx(DT + stall)
    assert gaps[k_late - 1] == pytest.approx(DT)
    assert all(g == pytest.approx(DT) for i, g in enumerate(gaps) if i != k_late - 2)


def test_the_clock_does_its_housekeeping_only_where_there_is_slack() -> None:
    calls: list[float] = []
    clock = MonotonicClock(idle=lambda: calls.append(clock.now()), idle_margin_s=0.02)
    now = clock.now()
    clock.sleep_until(now + 0.001)  # no slack: no housekeeping inside a sample
    assert calls == []
    clock.sleep_until(clock.now() + 0.3)
    assert len(calls) == 1


def test_the_real_time_log_syncs_in_its_own_thread_and_is_whole_on_close(tmp_path: Path) -> None:
    def syncers() -> int:
        return sum(t.name == "log-fsync" for t in threading.enumerate())

    now, before = [0.0], syncers()
    log = CsvLog(tmp_path / "a.csv", ("t_s", "x"), wall_clock=lambda: now[0], sync_in_background=True)
    assert syncers() == before + 1
    log.write((0.0, 1.0))
    now[0] = 1.5  # the flush interval has passed: rows written whole (the fsync is the helper's)
    log.write((0.055, 2.0))
    assert (tmp_path / "a.csv").read_text() == "t_s,x\n0,1\n0.055,2\n"
    log.write((0.11, 3.0))
    log.close()
    assert (tmp_path / "a.csv").read_text().splitlines()[-1] == "0.11,3"
    assert syncers() == before

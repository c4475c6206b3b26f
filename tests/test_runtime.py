"""The control loop's own logic: logging, interlocks, stop and fault handling."""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from fakes import ModelBoard, ProportionalController

from thermo_casadi.board.driver import Reading
from thermo_casadi.board.protocol import Status
from thermo_casadi.errors import SafetyTrip
from thermo_casadi.runtime.clock import SimulatedClock
from thermo_casadi.runtime.logger import CsvLog, EventLog
from thermo_casadi.runtime.loop import LOG_COLUMNS, ControlLoop, SetpointCommand
from thermo_casadi.runtime.safety import SafetyLimits, SafetyMonitor

DT = 0.055


class ConstantSchedule:
    def __init__(self, setpoint: float, duration_s: float) -> None:
        self.setpoint = setpoint
        self.duration_s = duration_s

    def update(self, t_s: float, temperature_c: float) -> SetpointCommand | None:
        if t_s >= self.duration_s:
            return None
        return SetpointCommand(self.setpoint, self.setpoint)


def run(
    tmp_path: Path,
    board: ModelBoard,
    duration_s: float = 5.0,
    setpoint: float = 60.0,
    limits: SafetyLimits | None = None,
):
    loop = ControlLoop(
        board,
        ProportionalController(),
        SafetyMonitor(limits or SafetyLimits(), 3.5, DT),
        SimulatedClock(),
        dt_s=DT,
        realtime=False,
    )
    log = CsvLog(tmp_path / "log.csv", LOG_COLUMNS)
    events = EventLog(tmp_path / "events.jsonl")
    result = loop.run(ConstantSchedule(setpoint, duration_s), log, events)
    log.close()
    events.close()
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    evs = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    return result, rows, evs


def test_completed_run_logs_one_row_per_sample_and_switches_heater_off(tmp_path: Path) -> None:
    board = ModelBoard()
    result, rows, evs = run(tmp_path, board, duration_s=5.0)
    assert result.status == "completed" and result.ok
    control = [r for r in rows if not r["record"]]
    assert result.samples == len(control) == len(rows) - 2 == math.ceil(5.0 / DT)
    assert [r["record"] for r in rows[-2:]] == ["end", "heater_off"]  # the sample that ended it is logged
    times = [float(r["t_s"]) for r in rows]
    assert all(abs(b - a - DT) < 1e-9 for a, b in itertools.pairwise(times))
    # every exchange is logged; voltage_v is what the board applied from each sample on, and
    # command_v reaches it one sample later
    assert [float(r["voltage_v"]) for r in rows] == pytest.approx(board.applied, abs=1e-9)
    assert [float(r["command_v"]) for r in control] == pytest.approx(board.applied[1:-1], abs=1e-9)
    # the last row is the board's answer to the heater-off, with a last temperature
    assert rows[-1]["record"] == "heater_off" and float(rows[-1]["voltage_v"]) == 0.0
    assert board.voltage == 0.0 and board.fan is True
    assert float(rows[-2]["temperature_c"]) > 55 and float(rows[-1]["temperature_c"]) > 55
    assert [e["event"] for e in evs] == ["start", "end"]


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        ("dead_after", "lost_board"),
        ("detached_after", "cannot_control"),
        ("stuck_on_after", "cannot_control"),
        ("sensor_open_after", "sensor_fault"),
        ("offset_after", "sensor_fault"),
    ],
)
def test_every_fault_trips_with_heater_off_and_intact_log(tmp_path: Path, fault: str, reason: str) -> None:
    board = ModelBoard()
    at = 40
    if fault == "offset_after":
        board.offset_after = (at, 60.0)  # a 60 C jump in one sample: not physics
    elif fault == "stuck_on_after":
        at = 250
        setattr(board, fault, at)
    else:
        setattr(board, fault, at)
    if fault == "detached_after":
        board.detached_after = 0  # heater never reaches the chip: full power, no rise
    result, rows, evs = run(
        tmp_path,
        board,
        duration_s=30.0,
        setpoint=40.0 if fault in ("stuck_on_after", "offset_after") else 95.0,
    )
    assert result.status == "tripped" and result.trip_reason == reason
    assert board.voltage == 0.0 and board.fan is True
    # log intact: every sample before the fault is there, with no gaps or torn rows, then the
    # tripping sample (if one arrived) and the heater-off: applied 0 V, or marked unconfirmed
    trip_rows = [r for r in rows if r["record"] == "trip"]
    assert len(rows) == result.samples + len(trip_rows) + 1
    assert len(trip_rows) == (0 if reason == "lost_board" else 1) and rows[-2:-1][0]["record"] in ("", "trip")
    if fault == "sensor_open_after":
        assert trip_rows[0]["temperature_c"] == "nan" and int(trip_rows[0]["flags"]) == int(
            Status.SENSOR_OPEN
        )
    if reason == "lost_board":  # the fake answers nothing after the fault: the heater-off is unconfirmed
        assert rows[-1]["record"] == "heater_off_unconfirmed" and board.heater_off_calls == 1
    else:
        assert rows[-1]["record"] == "heater_off" and float(rows[-1]["voltage_v"]) == 0.0
    assert all(len(r) == len(LOG_COLUMNS) and None not in r.values() for r in rows)
    assert evs[-2]["event"] == "trip" and evs[-2]["reason"] == reason
    # tripped within one sample of the fault becoming visible (detached: one runaway window)
    limit = {"detached_after": round(2.0 / DT) + 2, "stuck_on_after": at + round(2.0 / DT) + 2}
    assert result.samples <= limit.get(fault, at + 1)


def test_board_silent_from_the_first_exchange_still_leaves_a_record(tmp_path: Path) -> None:
    board = ModelBoard()
    board.dead_after = 0
    result, rows, evs = run(tmp_path, board)
    assert result.trip_reason == "lost_board" and result.samples == 0
    assert next(e["event"] for e in evs) == "start"  # written before the first exchange
    assert [r["record"] for r in rows] == ["heater_off_unconfirmed"] and rows[0]["voltage_v"] == "nan"


def test_over_temperature_trip_is_debounced(tmp_path: Path) -> None:
    limits = SafetyLimits(max_temperature_c=50.0)
    result, rows, _ = run(tmp_path, ModelBoard(), duration_s=10, setpoint=70.0, limits=limits)
    assert result.trip_reason == "over_temperature"
    temps = [float(r["temperature_c"]) for r in rows if not r["record"]]
    assert temps[-1] > 50.0  # the last control sample was already over ...
    assert sum(t > 50.0 for t in temps) == 1  # ... and the next one tripped (2-sample debounce)
    assert rows[-2]["record"] == "trip" and float(rows[-2]["temperature_c"]) > 50.0


def test_bug_in_controller_still_turns_heater_off(tmp_path: Path) -> None:
    board = ModelBoard()

    class Broken(ProportionalController):
        def step(self, setpoint_c: float, temperature_c: float):
            if temperature_c > 40:
                raise ZeroDivisionError("bug")
            return super().step(setpoint_c, temperature_c)

    loop = ControlLoop(
        board, Broken(), SafetyMonitor(SafetyLimits(), 3.5, DT), SimulatedClock(), dt_s=DT, realtime=False
    )
    log = CsvLog(tmp_path / "log.csv", LOG_COLUMNS)
    with pytest.raises(ZeroDivisionError):
        loop.run(ConstantSchedule(80, 10), log, EventLog(tmp_path / "e.jsonl"))
    assert board.voltage == 0.0
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))  # flushed before re-raising
    assert len(rows) >= 3 and float(rows[-2]["temperature_c"]) <= 40 and rows[-1]["record"] == "heater_off"


def test_stop_request_ends_run_cleanly(tmp_path: Path) -> None:
    board = ModelBoard()
    loop = ControlLoop(
        board,
        ProportionalController(),
        SafetyMonitor(SafetyLimits(), 3.5, DT),
        SimulatedClock(),
        dt_s=DT,
        realtime=False,
    )
    seen = []

    def on_sample(sample) -> None:
        seen.append(sample.k)
        if sample.k == 20:
            loop.request_stop()

    log = CsvLog(tmp_path / "log.csv", LOG_COLUMNS)
    result = loop.run(ConstantSchedule(60, 100), log, EventLog(tmp_path / "e.jsonl"), on_sample=on_sample)
    assert result.status == "stopped" and result.samples == 21 and seen[-1] == 20
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    assert (
        board.voltage == 0.0 and [r["record"] for r in rows[-2:]] == ["end", "heater_off"] and len(rows) == 23
    )


def test_csv_log_is_durable_and_never_torn(tmp_path: Path) -> None:
    now = [0.0]
    log = CsvLog(tmp_path / "a.csv", ("t_s", "x"), flush_interval_s=1.0, wall_clock=lambda: now[0])
    for i in range(10):
        log.write((i * 0.1, math.nan if i == 3 else i))
    assert (tmp_path / "a.csv").read_text() == "t_s,x\n"  # still in memory
    now[0] = 1.0
    log.write((1.0, 10))  # interval passed: everything so far is on disk, as whole lines
    text = (tmp_path / "a.csv").read_text()
    assert text.endswith("\n") and len(text.splitlines()) == 12 and ",nan" in text
    with pytest.raises(ValueError, match="row has 1 values, the log has 2 columns"):
        log.write((1,))
    log.close()


def test_safety_monitor_flags_and_rates() -> None:
    mon = SafetyMonitor(SafetyLimits(), v_max_v=3.5, dt_s=DT)
    mon.check(60.0, 1.0)
    mon.check(60.0, 1.0, Reading.of_model(60.0, 1.0, status=Status.HEATER_ON | Status.FAN_ON))
    for status, text in [
        (Status.SENSOR_OPEN, "open"),
        (Status.SENSOR_SHORT, "shorted"),
        (Status.WATCHDOG_TRIPPED, "watchdog"),
        (Status.OVER_TEMPERATURE, "cutoff"),
    ]:
        with pytest.raises(SafetyTrip, match=text):
            mon.check(60.0, 1.0, Reading.of_model(60.0, 1.0, status=status))
    with pytest.raises(SafetyTrip, match="reset"):
        mon.check(60.0, 1.0, replace(Reading.of_model(60.0, 1.0), reset_detected=True))
    with pytest.raises(SafetyTrip, match="reading is nan"):
        mon.check(math.nan, 1.0)


def test_rate_check_uses_the_boards_elapsed_time_after_a_host_stall() -> None:
    # 20 C in one 55 ms sample is 364 C/s: a sensor fault. The same 20 C over a 0.4 s stall of
    # the host (the board's clock says 0.4 s passed) is 50 C/s of ordinary heating.
    stalled = SafetyMonitor(SafetyLimits(), v_max_v=3.5, dt_s=DT)
    stalled.check(60.0, 3.0, Reading.of_model(60.0, 3.0, k=0, dt_s=DT))
    stalled.check(80.0, 3.0, replace(Reading.of_model(80.0, 3.0, k=1, dt_s=DT), board_time_s=0.4))
    jump = SafetyMonitor(SafetyLimits(), v_max_v=3.5, dt_s=DT)
    jump.check(60.0, 3.0, Reading.of_model(60.0, 3.0, k=0, dt_s=DT))
    with pytest.raises(SafetyTrip, match="faster than the chip can"):
        jump.check(80.0, 3.0, Reading.of_model(80.0, 3.0, k=1, dt_s=DT))

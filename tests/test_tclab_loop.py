"""The control loop on a TCLab: channels from the board, heater 2 held and logged, its trips in the log."""

from __future__ import annotations

import csv
import json
import urllib.parse
from pathlib import Path

import pytest

from thermo_casadi.board.tclab_loop import TCLabLoopBoard, open_tclab_loop
from thermo_casadi.board.tclab_safety import TCLabLimits
from thermo_casadi.channels import Channel, Channels, daq_channels
from thermo_casadi.errors import ConfigError
from thermo_casadi.interfaces import ControlOutput
from thermo_casadi.runtime.clock import SimulatedClock
from thermo_casadi.runtime.logger import CsvLog, EventLog
from thermo_casadi.runtime.loop import LOG_COLUMNS, ControlLoop, SetpointCommand, log_columns
from thermo_casadi.runtime.safety import SafetyLimits, SafetyMonitor

FAST = {"boot_wait_s": 0.3, "timeout_s": 0.3}


class Hold:
    """A set point for ``n`` samples (1 s each)."""

    def __init__(self, setpoint: float, n: int) -> None:
        self.setpoint, self.n = setpoint, n

    def update(self, t_s: float, temperature_c: float) -> SetpointCommand | None:
        return None if t_s >= self.n else SetpointCommand(self.setpoint, self.setpoint)


class Constant:
    """Heater 1 at a fixed %."""

    def __init__(self, pct: float) -> None:
        self.pct = pct

    def reset(self, temperature_c: float, setpoint_c: float) -> None:
        pass

    def set_preview(self, preview: object) -> None:
        pass

    def step(self, setpoint_c: float, temperature_c: float) -> ControlOutput:
        return ControlOutput(self.pct)

    def run_stats(self) -> None:
        return None


def lab_url(tmp_path: Path, extra: str = "") -> str:
    plant = tmp_path / "lab.yaml"
    plant.write_text("kind: tclab\nnoise_std_c: 0.0\n" + extra)
    return "tclabsim://?" + urllib.parse.urlencode({"boot_s": "0.2", "plant": str(plant)})


def run_loop(tmp_path: Path, board: TCLabLoopBoard, pct: float, n: int):
    loop = ControlLoop(
        board,
        Constant(pct),
        SafetyMonitor(SafetyLimits().replace(**board.channels.safety), 100.0, board.channels.dt_s),
        SimulatedClock(),
        dt_s=board.channels.dt_s,
        realtime=False,
    )
    with CsvLog(tmp_path / "log.csv", log_columns(loop.channels)) as log:
        events = EventLog(tmp_path / "events.jsonl")
        result = loop.run(Hold(40.0, n), log, events)
        events.close()
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    evs = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    return result, rows, evs


def test_the_daq_boards_log_columns_are_unchanged() -> None:
    assert log_columns(daq_channels()) == LOG_COLUMNS
    assert (daq_channels().input_column, daq_channels().command_column) == ("voltage_v", "command_v")


def test_a_tclab_run_logs_heater_percent_heater2_and_t2_and_ends_with_heaters_off(tmp_path: Path) -> None:
    with open_tclab_loop(lab_url(tmp_path), heater2_pct=30.0, **FAST) as board:
        result, rows, _ = run_loop(tmp_path, board, 60.0, 90)
        fw = board.lab.emulator.firmware
        assert (fw.q1, fw.q2) == (0.0, 0.0)  # both off before the port closed
    assert result.status == "completed"
    cols = list(rows[0])
    assert cols[3:8] == ["temperature_c", "heater1_pct", "command_pct", "heater2_pct", "t2_c"]
    assert "voltage_v" not in cols and "command_v" not in cols
    control = [r for r in rows if not r["record"]]
    assert len(control) == 90
    # heater 1 follows the controller one sample late; heater 2 is held at 30 % all run long
    assert [float(r["heater1_pct"]) for r in control[1:]] == pytest.approx([60.0] * 89)
    assert {float(r["heater2_pct"]) for r in control} == {30.0}
    assert float(control[-1]["temperature_c"]) > float(control[0]["temperature_c"]) + 3.0
    assert float(control[-1]["t2_c"]) > float(control[0]["t2_c"])  # heater 2 warms its own sensor
    assert {r["fan"] for r in rows} <= {"0", "False", ""}  # no fan on a TCLab
    last = rows[-1]
    assert last["record"] == "heater_off"
    assert (float(last["heater1_pct"]), float(last["heater2_pct"])) == (0.0, 0.0)


def test_the_tclab_over_temperature_trip_is_a_trip_row_with_the_reading_and_a_trip_event(
    tmp_path: Path,
) -> None:
    with open_tclab_loop(
        lab_url(tmp_path), heater2_pct=20.0, limits=TCLabLimits(trip_c=26.0), **FAST
    ) as board:
        result, rows, evs = run_loop(tmp_path, board, 100.0, 600)
        fw = board.lab.emulator.firmware
        assert (fw.q1, fw.q2) == (0.0, 0.0)
    assert result.status == "tripped" and result.trip_reason == "over_temperature"
    assert [r["record"] for r in rows[-2:]] == ["trip", "heater_off"]
    trip = rows[-2]
    assert float(trip["temperature_c"]) > 26.0  # the reading that tripped, in the log
    assert float(trip["heater1_pct"]) == 100.0 and float(trip["heater2_pct"]) == 20.0
    assert float(trip["t_s"]) == float(rows[-3]["t_s"]) + 1.0
    assert float(rows[-1]["heater1_pct"]) == float(rows[-1]["heater2_pct"]) == 0.0
    events = [e for e in evs if e["event"] == "trip"]
    assert len(events) == 1 and events[0]["reason"] == "over_temperature" and "T1" in events[0]["detail"]


def test_a_lockstep_emulator_refuses_another_sample_time_and_heater2_is_checked(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"sample time 2 s: the lock-step emulator advances .*1 s"):
        open_tclab_loop(lab_url(tmp_path), dt_s=2.0, **FAST)
    with pytest.raises(ConfigError, match=r"heater2 120.0: expected 0..100 %"):
        open_tclab_loop(lab_url(tmp_path), heater2_pct=120.0, **FAST)
    with open_tclab_loop(lab_url(tmp_path, "dt_s: 2.0\n"), dt_s=2.0, **FAST) as board:
        assert board.channels.dt_s == 2.0


def test_channels_round_trip_and_refuse_a_bad_unit() -> None:
    ch = Channels(
        Channel("heater1", "%"), 0.0, 100.0, Channel("T1", "C"), 1.0, (Channel("T2", "C"),), fan=False
    )
    back = Channels.from_dict(ch.to_dict())
    assert (back.input_column, back.logged_columns, back.fan) == ("heater1_pct", ("t2_c",), False)
    with pytest.raises(ConfigError, match=r"channel unit 'furlong': expected one of V, %"):
        Channel("x", "furlong")


def test_a_silent_board_ends_the_run_as_lost_with_the_heater_off_unconfirmed(tmp_path: Path) -> None:
    url = lab_url(tmp_path, "faults: {silent_at_s: 5.0}\n")
    with open_tclab_loop(url, heater2_pct=30.0, boot_wait_s=0.3, timeout_s=0.1) as board:
        result, rows, evs = run_loop(tmp_path, board, 50.0, 60)
    assert result.status == "tripped" and result.trip_reason == "lost_board"
    assert "the TCLab is silent" in (result.trip_detail or "")
    assert rows[-1]["record"] == "heater_off_unconfirmed"  # what the host cannot reach it cannot confirm
    assert {"heater_off_exchange_failed", "heater_off_unconfirmed"} <= {e["event"] for e in evs}

"""The GUI's logic, headless, on the lock-step simulated board."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from thermo_casadi.board.faults import Faults
from thermo_casadi.errors import ConfigError
from thermo_casadi.gui.live import LiveRun


def wait_for(predicate, timeout_s: float = 120.0) -> None:  # a hang guard, not a timing check
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.02)


@pytest.fixture
def live(tmp_path: Path):
    # no report.png (a second of matplotlib per run); the emergency-stop test's run draws it
    run = LiveRun(realtime=False, out_root=tmp_path, plots=False)
    yield run
    run.close()


@pytest.fixture
def live_with_report(tmp_path: Path):
    run = LiveRun(realtime=False, out_root=tmp_path)
    yield run
    run.close()


def latest(live: LiveRun) -> dict:
    return live.buffer.latest() or {}


def test_set_point_changes_while_running_are_followed(live: LiveRun) -> None:
    live.start()
    wait_for(lambda: abs(latest(live).get("temperature_c", 0) - 55) < 0.3 and latest(live)["t_s"] > 10)
    live.edit_steps([(80.0, 0.0)], start=1)  # add a step after the endless 55 C hold
    wait_for(lambda: abs(latest(live)["temperature_c"] - 80) < 0.3 and latest(live)["setpoint_c"] == 80)
    assert live.current_step() == 1
    with pytest.raises(ConfigError, match="step 0 has already started"):
        live.edit_steps([(60.0, 1.0)], start=0)
    with pytest.raises(ConfigError, match="outside the chip's safe range"):
        live.edit_steps([(130.0, 1.0)], start=2)


def test_gain_and_controller_changes_apply_while_running(live: LiveRun) -> None:
    prefilled = live.gains()  # what the window's kc / ti fields show before the first run
    live.start()
    wait_for(lambda: latest(live).get("t_s", 0) > 5)
    assert live.status()["gains"] == pytest.approx((prefilled.kc, prefilled.ti_s))
    assert prefilled.kc == pytest.approx(0.2107, rel=0.05)  # the paper's ITSE gains on model 4
    live.set_tuning(kc=0.3, ti_s=0.3)
    wait_for(lambda: live.status()["gains"] == (0.3, 0.3))
    live.set_tuning(controller="paper", anti_windup=False)
    wait_for(lambda: live.status()["gains"] is not None and live._switch.active.kind == "linearizing")
    assert live._switch.active.controller.options.anti_windup == "none"
    t0 = latest(live)["t_s"]
    wait_for(lambda: latest(live)["t_s"] > t0 + 20)
    assert abs(latest(live)["temperature_c"] - 55) < 0.5  # still holding after the switch
    with pytest.raises(ConfigError, match="controller = 'mpc9'"):
        live.set_tuning(controller="mpc9")


def test_emergency_stop_turns_the_heater_off_within_one_sample(live_with_report: LiveRun) -> None:
    live = live_with_report
    live.start()
    wait_for(lambda: latest(live).get("t_s", 0) > 5)
    sim = live.session.board.simulator
    assert sim.firmware.applied_dac() > 0
    samples_before = live.session.loop.live["samples"]
    live.emergency_stop()
    result = live.stop()
    assert result.status == "stopped" and sim.firmware.applied_dac() == 0
    assert result.loop.samples - samples_before <= 2  # the sample in progress, then the stop
    events = [json.loads(x) for x in (live.run_dir / "events.jsonl").read_text().splitlines()]
    assert events[-1]["event"] == "end" and any(e["event"] == "stop" for e in events)
    for name in ("log.csv", "metrics.json", "run.yaml", "report.png"):
        assert (live.run_dir / name).exists(), name


def test_a_trip_is_reported_with_the_heater_off(tmp_path: Path) -> None:
    live = LiveRun(realtime=False, out_root=tmp_path, faults=Faults(sensor_open_at_s=3.0), plots=False)
    try:
        live.start()
        wait_for(lambda: not live.running)
        st = live.status()
        assert st["state"] == "tripped" and st["trip"].startswith("sensor_fault")
        assert live.session.board.simulator.firmware.applied_dac() == 0
    finally:
        live.close()


def test_pause_freezes_the_hold_and_save_load_round_trip(live: LiveRun, tmp_path: Path) -> None:
    live.edit_steps([(60.0, 30.0), (70.0, 0.0)], start=0)
    path = live.save_program(tmp_path / "sched.yaml")
    live.load_program(path)
    assert [(s.temperature_c, s.hold_s) for s in live.steps()] == [(60.0, 30.0), (70.0, 0.0)]
    live.start()
    live.pause()  # at once: the lock-step board runs 30 s of hold in a fraction of a second
    wait_for(lambda: latest(live).get("t_s", 0) > 60)
    assert live.current_step() == 0 and live.status()["frozen"]  # 60 s later, still the 30 s hold
    assert abs(latest(live)["temperature_c"] - 60) < 0.5  # holding the set point meanwhile
    live.resume()
    wait_for(lambda: live.current_step() == 1)


def test_switching_to_the_mpc_while_running(live: LiveRun) -> None:
    live.edit_steps([(60.0, 20.0), (90.0, 0.0)], start=0)
    live.start()
    wait_for(lambda: latest(live).get("t_s", 0) > 3)
    live.set_tuning(controller="mpc")
    wait_for(lambda: live._switch.active.__class__.__name__ == "MpcController")
    wait_for(lambda: live.current_step() == 1 and abs(latest(live)["temperature_c"] - 90) < 0.3)
    assert live.status()["gains"] is None  # the MPC has no PI gains to show


def test_an_edited_step_is_checked_against_the_programs_host_trip_limit(
    live: LiveRun, tmp_path: Path
) -> None:
    program = tmp_path / "low_trip.yaml"
    program.write_text(
        "name: low trip\nlimits: {max_temperature_c: 90}\n"
        "stages:\n  - name: s\n    steps:\n      - {name: a, temperature_c: 60, hold_s: 5}\n"
    )
    live.load_program(program)
    live.edit_steps([(80.0, 5.0)], start=0)
    assert live.program.safety.max_temperature_c == 90  # an edit keeps the program's host limits
    with pytest.raises(ConfigError, match="below the host trip limit 90 C"):
        live.edit_steps([(89.8, 5.0)], start=0)

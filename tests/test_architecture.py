"""The seams between layers: sim:// as a pyserial URL, one Reading, one controller Protocol."""

from __future__ import annotations

import types
from pathlib import Path

import pytest
import serial

import thermo_casadi.board  # noqa: F401  (registers sim://)
from thermo_casadi.board.driver import Board, Reading, open_board
from thermo_casadi.board.protocol import Status
from thermo_casadi.board.urlhandler.protocol_sim import parse_sim_url, sim_url
from thermo_casadi.errors import ConfigError, SafetyTrip
from thermo_casadi.interfaces import Controller
from thermo_casadi.model import paper_model
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.pcr.runner import RunSettings, run_program
from thermo_casadi.runtime.safety import SafetyLimits, SafetyMonitor

from fakes import ModelBoard, ProportionalController  # isort: skip


def test_serial_for_url_opens_the_simulated_board_behind_a_plain_board(repo: Path) -> None:
    plant = repo / "configs" / "plants" / "model4_flaky.yaml"
    port = serial.serial_for_url(f"sim://?plant={plant}&clock=lockstep", timeout=0.2)
    sim = port.emulator
    assert sim.config.name == "model4_flaky" and sim.firmware is not None
    # the driver is handed a port and knows nothing of what is behind it
    with Board(port, calibration=sim.config.sensor, retries=6) as board:
        info = board.identify()
        assert info.simulated and info.lockstep and info.sample_period_s == pytest.approx(0.055)
        assert board.exchange(2.0).voltage_v == pytest.approx(2.0, abs=0.002)
    assert port.emulator is None and not port.is_open  # closing the port stopped the board


def test_open_board_takes_a_sim_url_and_the_short_form(repo: Path) -> None:
    with open_board("sim://?clock=realtime") as board:
        assert board.info.simulated and not board.info.lockstep
    with open_board("sim") as board:  # the short form: sim:// (paper model 4, lock-step)
        assert board.info.lockstep and board.simulator.config.name == "paper_model4"
    # an in-memory plant goes to the URL handler before the port opens
    with open_board("sim://", plant=paper_model(2)) as board:
        assert board.simulator.config.model.name == paper_model(2).name


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("sim://?plnt=a.yaml", "unknown option 'plnt'"),
        ("sim://?clock=fast", "clock = 'fast': expected one of lockstep, realtime"),
        ("sim://host/path", "takes only a query"),
        ("sim://?clock=lockstep&clock=realtime", "'clock' given 2 times"),
    ],
)
def test_bad_sim_urls_name_the_option(url: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_sim_url(url)
    with pytest.raises(ConfigError, match=message):
        open_board(url)


def test_sim_url_round_trips() -> None:
    url = sim_url("plants/a b.yaml", None, "realtime")
    assert parse_sim_url(url) == {"plant": "plants/a b.yaml", "clock": "realtime"}


def test_the_safety_checks_read_typed_flags_and_a_misspelt_flag_fails_loudly() -> None:
    mon = SafetyMonitor(SafetyLimits(), v_max_v=3.5, dt_s=0.055)
    mon.check(60.0, 1.0, Reading.of_model(60.0, 1.0))
    with pytest.raises(SafetyTrip, match="sensor open"):
        mon.check(math_nan(), 1.0, Reading.of_model(math_nan(), 1.0, status=Status.SENSOR_OPEN))
    # an object that is not a Reading (a fake with a typo) is an error, never "safe"
    with pytest.raises(AttributeError, match="sensor_open"):
        mon.check(60.0, 1.0, types.SimpleNamespace(sensor_opn=True))  # type: ignore[arg-type]


def math_nan() -> float:
    return float("nan")


def test_every_controller_kind_implements_the_protocol(tmp_path: Path) -> None:
    from thermo_casadi.gui.live import SwitchableController
    from thermo_casadi.runtime.prepare import prepare_controller

    pi = prepare_controller("paper", tmp_path / "pi").controller
    mpc = prepare_controller("mpc", tmp_path / "mpc").controller
    for ctl in (pi, mpc, SwitchableController(pi), ProportionalController()):
        assert isinstance(ctl, Controller), type(ctl).__name__
    assert pi.run_stats() is None and mpc.run_stats()["horizon"] == mpc.settings.horizon
    assert pi.model is pi.controller.model and mpc.model.name == pi.model.name


def test_the_runner_gives_every_controller_the_programs_preview(tmp_path: Path) -> None:
    program = program_from_dict(
        {
            "name": "two steps",
            "stages": [
                {
                    "name": "s",
                    "steps": [
                        {"name": "a", "temperature_c": 40, "hold_s": 0.11},
                        {"name": "b", "temperature_c": 50, "hold_s": 0.11},
                    ],
                }
            ],
        }
    )
    seen: list[list[float]] = []

    class Recorder(ProportionalController):
        def reset(self, temperature_c: float, setpoint_c: float) -> None:
            super().reset(temperature_c, setpoint_c)
            seen.append(list(self.previews[-1](4)))  # what the controller sees at the start

    run_program(program, ModelBoard(), Recorder(), tmp_path, RunSettings(final_hold_s=0.0))
    assert len(seen) == 1 and len(seen[0]) == 4 and seen[0][0] == pytest.approx(40.0)

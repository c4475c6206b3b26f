"""The TCLab emulator: the sketch's text protocol, the energy balance, the reset on open, the faults."""

from __future__ import annotations

import math
import struct
import time
from pathlib import Path

import pytest
import serial
from scipy.optimize import fsolve

import thermo_casadi.board  # noqa: F401  (registers tclabsim://)
from thermo_casadi.board.tclab_firmware import C_PER_CODE, TCLabFirmware
from thermo_casadi.board.tclab_plant import TCLabFaults, TCLabParams, TCLabPlant, load_tclab_params
from thermo_casadi.errors import ConfigError

QUIET = TCLabParams(noise_std_c=0.0)


def firmware(params: TCLabParams = QUIET, clock: str = "lockstep", now=time.monotonic) -> TCLabFirmware:
    return TCLabFirmware(params, clock, now)  # type: ignore[arg-type]


def ask(fw: TCLabFirmware, line: str) -> str | None:
    reply = fw.handle(line.encode())
    return None if reply is None else reply.decode()


def test_the_shipped_plant_file_holds_the_defaults(repo: Path) -> None:
    assert load_tclab_params(repo / "configs" / "plants" / "tclab.yaml") == TCLabParams()
    assert load_tclab_params("tclab") == TCLabParams()  # by its shipped name


def test_heater_commands_clip_and_answer_as_the_sketch() -> None:
    fw = firmware()
    assert ask(fw, "Q1 150") == "100.000\r\n"
    assert ask(fw, "q2 -3") == "0.000\r\n"  # names are case-insensitive
    assert ask(fw, "Q2 37.5\r") == "37.500\r\n"
    assert ask(fw, "R1") == "100.000\r\n" and ask(fw, "R2") == "37.500\r\n"
    assert fw.pwm() == (200, 37)  # int(Q * P / 100) with the default limits 200 and 100
    assert ask(fw, "P1 300") == "255.000\r\n" and fw.pwm()[0] == 255
    assert ask(fw, "LED 50") == "50.000\r\n"
    assert ask(fw, "VER") == "TCLab Firmware 2.0.1 Arduino Uno\r\n"
    assert ask(fw, "") is None


@pytest.mark.parametrize("stop", ["X", "A", "HELLO"])
def test_x_a_and_unknown_commands_switch_both_heaters_off(stop: str) -> None:
    fw = firmware()
    ask(fw, "Q1 80")
    ask(fw, "Q2 60")
    reply = ask(fw, stop)
    assert reply == {"X": "Stop\r\n", "A": "Start\r\n"}.get(stop, "HELLO\r\n")  # unknown: echoed
    assert (fw.q1, fw.q2) == (0.0, 0.0) and fw.pwm() == (0, 0)


def test_temperatures_are_the_sketchs_conversion_of_10_bit_codes() -> None:
    one = firmware(QUIET.replace(firmware="1.4"))
    t = float(ask(one, "T1") or "nan")
    assert t == pytest.approx(23.0, abs=C_PER_CODE)
    code = (t + 50.0) / C_PER_CODE  # 1.4: one read, so an integer code
    assert code == pytest.approx(round(code), abs=0.01)
    assert ask(one, "VER") == "TCLab Firmware 1.4 Arduino Uno\r\n"
    assert ask(one, "T1B") == "T1B\r\n"  # 1.4 has no binary commands: unknown, heaters off
    noisy = firmware(TCLabParams(noise_std_c=0.5))
    means = {float(ask(noisy, "T2") or "nan") for _ in range(20)}
    # 2.0.1 averages ten reads: values between the codes, on a grid of a tenth of a code
    assert any(abs((m + 50.0) / C_PER_CODE - round((m + 50.0) / C_PER_CODE)) > 0.05 for m in means)
    for m in means:
        tenths = (m + 50.0) / C_PER_CODE * 10
        assert tenths == pytest.approx(round(tenths), abs=0.02)


def test_binary_commands_answer_four_byte_floats() -> None:
    fw = firmware()
    (q,) = struct.unpack("<f", fw.handle(b"Q1B 42.5") or b"")
    assert q == 42.5 and fw.q1 == 42.5
    (t,) = struct.unpack("<f", fw.handle(b"T1B") or b"")
    assert t == pytest.approx(23.0, abs=C_PER_CODE)


def steady_state(params: TCLabParams, q1_w: float, q2_w: float) -> tuple[float, float]:
    """The heaters' steady state solved from the documented balance, independently of the plant's code."""
    ta = params.ambient_c + 273.15
    ua, ucs = params.u_w_per_m2k * params.area_m2, params.u_w_per_m2k * params.coupling_area_m2
    eps_sigma = params.emissivity * 5.67e-8
    ra, rcs = eps_sigma * params.area_m2, eps_sigma * params.coupling_area_m2

    def balance(h: list[float]) -> list[float]:
        h1, h2 = h
        q12 = ucs * (h2 - h1) + rcs * (h2**4 - h1**4)
        return [
            ua * (ta - h1) + ra * (ta**4 - h1**4) + q12 + q1_w,
            ua * (ta - h2) + ra * (ta**4 - h2**4) - q12 + q2_w,
        ]

    h1, h2 = fsolve(balance, [ta + 30, ta + 10])
    return h1 - 273.15, h2 - 273.15


def test_heating_at_q1_100_reaches_the_energy_balances_steady_state() -> None:
    fw = firmware()
    ask(fw, "Q1 100")
    assert fw.plant.heater_c[0] == pytest.approx(23.0)
    fw.advance(2.0)  # the first seconds: dH1/dt = alpha1 * 100 / (m cp) (1.96 W / 4.4 J/K, about 0.45 K/s)
    slope = QUIET.alpha1_w_per_pct * 100.0 / (QUIET.mass_kg * QUIET.cp_j_per_kgk)
    assert fw.plant.heater_c[0] - 23.0 == pytest.approx(2.0 * slope, rel=0.05)
    assert fw.plant.sensor_c[0] - 23.0 < 0.1  # the TMP36 lags its heater (tau 27 s)
    for _ in range(1800):  # lock-step: each Q1 command is one 1 s sample
        ask(fw, "Q1 100")
    h1, h2 = steady_state(QUIET, 100.0 * QUIET.alpha1_w_per_pct, 0.0)
    assert 75.0 < h1 < 95.0  # the measured records' gain, about 0.6-0.85 C per % (docs/tclab.md)
    assert fw.plant.heater_c[0] == pytest.approx(h1, abs=0.3)
    assert fw.plant.heater_c[1] == pytest.approx(h2, abs=0.3)  # heater 2 warms through the coupling
    assert h2 > 25.0
    assert float(ask(fw, "T1") or "nan") == pytest.approx(h1, abs=0.5)


def test_pwm_limit_scales_the_power() -> None:
    plant = TCLabPlant(QUIET)
    a1, a2 = QUIET.alpha1_w_per_pct, QUIET.alpha2_w_per_pct
    assert plant.power_w(200, 0) == pytest.approx((100.0 * a1, 0.0))  # the default limits: alpha * 100 %
    assert plant.power_w(0, 100) == pytest.approx((0.0, 100.0 * a2))
    fw = firmware()
    ask(fw, "P1 100")
    ask(fw, "Q1 100")
    assert fw.pwm() == (100, 0) and plant.power_w(*fw.pwm())[0] == pytest.approx(50.0 * a1)  # half the duty


def test_the_realtime_clock_follows_the_wall_clock() -> None:
    clock = [100.0]
    fw = firmware(clock="realtime", now=lambda: clock[0])
    ask(fw, "Q1 100")
    clock[0] += 10.0
    ask(fw, "R1")  # no sample command: time passes all the same
    assert fw.time_s == pytest.approx(10.0)
    slope = QUIET.alpha1_w_per_pct * 100.0 / (QUIET.mass_kg * QUIET.cp_j_per_kgk)  # K/s at the start
    assert fw.plant.heater_c[0] - 23.0 == pytest.approx(10.0 * slope, rel=0.1)


def test_faults_stuck_sensor_detached_heater_silent_board() -> None:
    stuck = firmware(QUIET.replace(faults=TCLabFaults(stuck_sensor_at_s=5.0)))
    for _ in range(6):
        ask(stuck, "Q1 100")
    frozen = ask(stuck, "T1")
    for _ in range(200):
        ask(stuck, "Q1 100")
    assert ask(stuck, "T1") == frozen and stuck.plant.sensor_c[0] > 40.0  # hot, but T1 does not move

    detached = firmware(QUIET.replace(faults=TCLabFaults(heater_detached_at_s=0.0)))
    for _ in range(200):
        ask(detached, "Q1 100")
    assert ask(detached, "R1") == "100.000\r\n"  # the sketch does not know
    assert detached.plant.heater_c[0] < 24.0  # coupling from heater 2 (off) only: nothing

    silent = firmware(QUIET.replace(faults=TCLabFaults(silent_at_s=3.0)))
    replies = [ask(silent, "Q1 100") for _ in range(5)]
    assert replies[:2] == ["100.000\r\n"] * 2 and replies[3:] == [None, None]
    assert silent.pwm() == (200, 0)  # no watchdog: the heater stays on


def test_the_pty_board_ignores_the_line_after_open_and_resets_on_reopen() -> None:
    port = serial.serial_for_url("tclabsim://?boot_s=0.5", timeout=0.3)
    try:
        port.write(b"VER\n")  # at once after the open: the Uno is still in its boot loader
        assert port.readline() == b""
        time.sleep(0.4)
        port.write(b"Q1 70\n")
        assert port.readline() == b"70.000\r\n"
        sim = port.emulator
        assert sim is not None and sim.counters.deaf_bytes == 4
    finally:
        port.close()
    assert sim.error is None


def test_reopening_the_pty_resets_the_sketch() -> None:
    from thermo_casadi.board.tclab_sim import TCLabSimBoard

    with TCLabSimBoard(QUIET.replace(boot_s=0.2)) as sim:
        for expect in ("0.000", "0.000"):
            with serial.Serial(sim.port, 115200, timeout=1.0) as port:
                time.sleep(0.3)
                port.write(b"R1\n")
                assert port.readline() == f"{expect}\r\n".encode()  # heaters off after each reset
                port.write(b"Q1 55\n")
                assert port.readline() == b"55.000\r\n"
            time.sleep(0.05)
        assert sim.counters.opens == 2 and sim.error is None


def test_bad_plant_files_and_urls_are_one_line_errors(tmp_path: Path) -> None:
    bad = tmp_path / "lab.yaml"
    bad.write_text("kind: thermal_network\nC1_j_per_k: 0.001\n")  # a DAQ chip's plant file
    with pytest.raises(
        ConfigError, match=r"lab.yaml: kind = 'thermal_network': expected tclab \(a TCLab plant"
    ):
        load_tclab_params(bad)
    bad.write_text("kind: tclab\nalpha1_w_per_pct: 5.0\n")
    with pytest.raises(ConfigError, match=r"lab.yaml: alpha1_w_per_pct = 5.0: expected"):
        load_tclab_params(bad)
    bad.write_text("kind: tclab\nfaults: {stuck_at_s: 3.0}\n")
    with pytest.raises(ConfigError, match=r"lab.yaml: faults.stuck_at_s: unknown key.*stuck_sensor_at_s"):
        load_tclab_params(bad)
    with pytest.raises(ConfigError, match=r"firmware = '3.0': expected one of 1.4, 2.0.1"):
        serial.serial_for_url("tclabsim://?firmware=3.0")
    with pytest.raises(ConfigError, match=r"unknown option 'speed'"):
        serial.serial_for_url("tclabsim://?speed=2")
    assert math.isinf(TCLabParams().faults.silent_at_s)


def test_the_realtime_pty_board_heats_with_the_wall_clock() -> None:
    port = serial.serial_for_url("tclabsim://?clock=realtime&boot_s=0", timeout=1.0)
    try:
        time.sleep(0.1)
        port.write(b"Q1 100\n")
        assert port.readline() == b"100.000\r\n"
        start = time.monotonic()
        time.sleep(2.0)  # no command: the plant follows the wall clock on its own
        sim = port.emulator
        assert sim is not None
        with sim.lock:  # brought up to the wall clock now, not at the serving thread's next poll
            sim.firmware.follow_wall_clock()  # (a busy machine may hold that thread back)
            elapsed, heater = sim.firmware.time_s, sim.firmware.plant.heater_c[0]
        assert elapsed == pytest.approx(time.monotonic() - start, abs=0.5)
        slope = QUIET.alpha1_w_per_pct * 100.0 / (QUIET.mass_kg * QUIET.cp_j_per_kgk)  # 1.96 W on 4.4 J/K
        assert heater - 23.0 == pytest.approx(slope * elapsed, rel=0.15)
    finally:
        port.close()

"""``thermo-casadi tclab-check`` on the emulator: firmware and sensors, the heat test, and its ways out."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

URL = "tclabsim://?boot_s=0.2"


def check(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "thermo_casadi", "tclab-check", "--device", URL, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_the_check_reports_the_board_and_heats_t1() -> None:
    out, err = check("--heat", "100", "--samples", "10", "--dt", "0.5").communicate(timeout=60)
    lines = out.splitlines()
    assert lines[0].startswith(f"tclab-check: {URL}: TCLab firmware 2.0.1 (Arduino Uno); T1 ")
    assert lines[-1].startswith("tclab-check: T1 ") and lines[-1].endswith(" s at Q1 100 %")
    t_start, t_end = (float(x) for x in lines[-1].split("T1 ")[1].split(" C in")[0].split(" -> "))
    assert t_end > t_start  # 9 s of plant time at 1.9 W: the heater's 0.5 K/s reaches the sensor, lagged
    assert "heaters off: Q1 0, Q2 0, X sent (emulator: Q1 0 %, Q2 0 %)" in err


def test_a_trip_is_exit_3_and_one_line() -> None:
    proc = check("--heat", "100", "--samples", "60", "--trip-c", "23.5", "--dt", "0.5")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3
    assert err.strip().splitlines()[-1].startswith("thermo-casadi: safety trip: over_temperature (T1 = ")


@pytest.mark.parametrize(
    ("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGHUP, 143), (signal.SIGINT, 130)]
)
def test_a_stop_signal_ends_the_heat_test_with_both_heaters_off(sig: int, status: int) -> None:
    proc = check("--heat", "80", "--samples", "600")
    try:
        assert proc.stdout.readline().startswith("tclab-check: ")
        assert proc.stdout.readline().strip().startswith("0.0 s: Q1 80.0 %")  # heating
    finally:
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == status
    assert "(emulator: Q1 0 %, Q2 0 %)" in err

"""The host's TCLab board on the emulator: protocol, garbage, a silent board, limits, every way out."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import urllib.parse
from pathlib import Path
from types import SimpleNamespace

import pytest

from thermo_casadi.board.tclab_board import TCLabBoard, open_tclab
from thermo_casadi.board.tclab_ports import find_tclab, resolve_tclab_device
from thermo_casadi.board.tclab_safety import TCLabLimits, TCLabSafety
from thermo_casadi.errors import BoardError, BoardTimeout, ConfigError, SafetyTrip

FAST = {"boot_wait_s": 0.3, "timeout_s": 0.3}


def plant_file(tmp_path: Path, faults: str = "", firmware: str = "2.0.1") -> Path:
    p = tmp_path / "lab.yaml"
    p.write_text(
        f"kind: tclab\nnoise_std_c: 0.0\nfirmware: '{firmware}'\n" + (f"faults: {faults}\n" if faults else "")
    )
    return p


def url(plant: Path | None = None) -> str:
    query = {"boot_s": "0.2", **({"plant": str(plant)} if plant else {})}
    return "tclabsim://?" + urllib.parse.urlencode(query)


def heaters(board: TCLabBoard) -> tuple[float, float]:
    fw = board.emulator.firmware  # type: ignore[union-attr]
    return fw.q1, fw.q2


@pytest.mark.parametrize(("firmware", "major"), [("2.0.1", 2), ("1.4", 1)])
def test_open_waits_for_the_boot_identifies_and_heats(tmp_path: Path, firmware: str, major: int) -> None:
    with open_tclab(url(plant_file(tmp_path, firmware=firmware)), **FAST) as board:
        assert board.info is not None and board.info.major == major and board.info.version == firmware
        assert board.emulator.counters.deaf_bytes == 0  # it waited: nothing sent into the boot loader
        first = board.sample(100.0)
        for _ in range(120):
            last = board.sample(100.0)
        assert first.q1_pct == 100.0 and last.t1_c > first.t1_c + 10.0  # 2 minutes at 1 W
        ch = board.channels
        assert (ch.input.name, ch.input.unit, ch.output.name, ch.dt_s) == ("heater1", "%", "T1", 1.0)
        assert (ch.input_column, ch.command_column, ch.logged_columns) == (
            "heater1_pct",
            "command_pct",
            ("heater2_pct", "t2_c"),
        )


def test_garbage_lines_are_skipped_and_the_samples_are_those_of_a_clean_line(tmp_path: Path) -> None:
    runs = {}
    for name, faults in (("clean", ""), ("noisy", "{garbage_prob: 0.5}")):
        with open_tclab(url(plant_file(tmp_path, faults)), **FAST) as board:
            runs[name] = [board.sample(80.0, 20.0) for _ in range(40)]
            stats = board.stats
        if name == "noisy":
            assert stats.garbage_lines > 20 and stats.timeouts == 0
    # flat lists: pytest.approx takes no nested sequences
    key = [x for r in runs["clean"] for x in (r.q1_pct, r.q2_pct, r.t1_c, r.t2_c)]
    assert [x for r in runs["noisy"] for x in (r.q1_pct, r.q2_pct, r.t1_c, r.t2_c)] == pytest.approx(key)


def test_a_silent_board_is_a_one_line_timeout_and_its_heater_stays_on(tmp_path: Path) -> None:
    board = open_tclab(url(plant_file(tmp_path, "{silent_at_s: 5.0}")), timeout_s=0.1, boot_wait_s=0.3)
    try:
        with pytest.raises(
            BoardTimeout, match=r"no reply to 'Q1 100' after 3 tries of 0.1 s \(the TCLab is silent"
        ):
            for _ in range(10):
                board.sample(100.0)
        assert board.stats.timeouts >= 3
        # the sketch has no watchdog: what the host cannot reach stays on (docs/tclab.md, the safety note)
        assert heaters(board)[0] == 100.0
    finally:
        board.close()


def exit_path(board: TCLabBoard, path: str) -> None:
    for _ in range(5):
        board.sample(60.0, 40.0)
    assert heaters(board) == (60.0, 40.0)
    if path == "interrupt":
        raise KeyboardInterrupt
    if path == "exception":
        raise RuntimeError("a bug in the host's code")
    if path == "trip":
        while True:
            board.sample(100.0, 40.0)


@pytest.mark.parametrize("path", ["completed", "trip", "interrupt", "exception"])
def test_every_way_out_leaves_both_heaters_at_0(tmp_path: Path, path: str) -> None:
    expected = {"trip": SafetyTrip, "interrupt": KeyboardInterrupt, "exception": RuntimeError}.get(path)
    board = open_tclab(url(plant_file(tmp_path)), limits=TCLabLimits(trip_c=30.0), **FAST)
    sim = board.emulator
    with pytest.raises(expected) if expected else _Nothing(), board:
        exit_path(board, path)
    assert (sim.firmware.q1, sim.firmware.q2) == (0.0, 0.0)
    assert board._closed and sim.counters.unknown_commands == 0


class _Nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return False


CHILD = textwrap.dedent(
    """
    import sys
    from thermo_casadi.board.tclab_board import open_tclab
    from thermo_casadi.runtime.signals import StopOnSignals

    signals = StopOnSignals(lambda name: False)  # nothing to hand the stop to: KeyboardInterrupt here
    board = open_tclab(sys.argv[1], boot_wait_s=0.3, timeout_s=0.3)
    sim = board.emulator
    try:
        with signals, board:
            print("heating", flush=True)
            while True:
                board.sample(60.0, 40.0)
    except KeyboardInterrupt:
        pass
    print("heaters", sim.firmware.q1, sim.firmware.q2, flush=True)
    sys.exit(signals.exit_code or 0)
    """
)


@pytest.mark.parametrize(
    ("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGHUP, 143), (signal.SIGINT, 130)]
)
def test_a_stop_signal_leaves_both_heaters_at_0(tmp_path: Path, sig: int, status: int) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, url(plant_file(tmp_path))], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline() == "heating\n"
    finally:
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
    assert out.strip() == "heaters 0.0 0.0" and proc.returncode == status


def test_a_stuck_sensor_trips_when_the_heater_moves(tmp_path: Path) -> None:
    board = open_tclab(url(plant_file(tmp_path, "{stuck_sensor_at_s: 0.0}")), **FAST)
    with (
        pytest.raises(SafetyTrip, match=r"sensor_stuck \(T1 read .* for 60 s while heater 1 went 30..60 %"),
        board,
    ):
        for k in range(100):
            board.sample(30.0 if k % 2 else 60.0)
    assert k == 60 and heaters(board) == (0.0, 0.0)


def test_the_rate_and_temperature_limits() -> None:
    safety = TCLabSafety()
    assert safety.check(0.0, 25.0, 25.0, 50.0) is None
    assert safety.check(1.0, 25.5, 25.0, 50.0) is None
    reason, detail = safety.check(2.0, 32.0, 25.0, 50.0) or ("", "")
    assert reason == "sensor_rate" and "T1 moved +6.50 C in 1.00 s, limit 5 C/s" in detail
    assert TCLabSafety().check(0.0, 25.0, 70.5, 0.0) == ("over_temperature", "T2 = 70.50 C, limit 70 C")
    assert TCLabSafety().check(0.0, float("nan"), 25.0, 0.0)[0] == "over_temperature"  # type: ignore[index]


def test_port_discovery_by_usb_id() -> None:
    ports = [
        SimpleNamespace(device="/dev/ttyS0", vid=None, pid=None),
        SimpleNamespace(device="/dev/ttyUSB0", vid=0x0403, pid=0x6001),  # an FTDI cable: not a TCLab
        SimpleNamespace(device="/dev/ttyACM0", vid=0x2341, pid=0x0043),  # Arduino Uno R3
    ]
    assert find_tclab(ports) == "/dev/ttyACM0"
    with pytest.raises(
        BoardError,
        match=r"no Arduino found by USB id \(serial ports: /dev/ttyS0, /dev/ttyUSB0 \(0403:6001\)\)",
    ):
        find_tclab(ports[:2])
    assert resolve_tclab_device("tclab:///dev/ttyACM1") == "/dev/ttyACM1"
    assert resolve_tclab_device("tclab://", find=lambda: "/dev/ttyACM7") == "/dev/ttyACM7"
    with pytest.raises(ConfigError, match="three slashes"):
        resolve_tclab_device("tclab://dev/ttyACM0")
    with pytest.raises(BoardError, match="cannot open serial port"):
        open_tclab("tclab:///dev/no_such_tclab", **FAST)


def test_a_sample_time_below_half_a_second_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"tclabsim://: sample time 0.2 s: expected at least 0.5 s"):
        open_tclab("tclabsim://", dt_s=0.2, **FAST)


@pytest.mark.parametrize("device", ["tclab:///dev/ttyACM0", "tclabsim://?boot_s=0"])
def test_commands_for_the_daq_board_refuse_a_tclab_in_one_line(
    tmp_path: Path, device: str, capsys: pytest.CaptureFixture
) -> None:
    from thermo_casadi.cli import main

    out = str(tmp_path / "e")
    argv = ["calibrate", "--point", "25", "--point", "60", "--no-prompt", "--device", device, "--out", out]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{device}: a TCLab, not the DAQ board this command drives" in err
    assert not (tmp_path / "e").exists()


class ScriptedPort:
    """A port that answers each written line with the next canned reply (for VER's wordings)."""

    def __init__(self, replies: list[bytes]) -> None:
        self.replies, self.out, self.timeout, self.in_waiting = list(replies), b"", 1.0, 0

    def write(self, data: bytes) -> None:
        self.out += self.replies.pop(0) if self.replies else b""

    def readline(self) -> bytes:
        line, sep, rest = self.out.partition(b"\n")
        self.out = rest
        return line + sep

    def reset_input_buffer(self) -> None:
        self.out = b""

    def close(self) -> None:
        pass


@pytest.mark.parametrize(
    ("reply", "version", "major"),
    [
        (b"TCLab Firmware 2.0.1 Arduino Uno\r\n", "2.0.1", 2),
        (b"\xfe\x01garbage\r\nTCLab Firmware Version 1.4\r\n", "1.4", 1),  # noise first, other words
    ],
)
def test_ver_tells_the_firmware_apart(reply: bytes, version: str, major: int) -> None:
    board = TCLabBoard(ScriptedPort([reply]), "scripted")  # type: ignore[arg-type]
    info = board.identify()
    assert (info.version, info.major) == (version, major)


def test_an_unknown_firmware_generation_is_refused() -> None:
    board = TCLabBoard(ScriptedPort([b"TCLab Firmware 3.0.0 Arduino Uno\r\n"]), "scripted")  # type: ignore[arg-type]
    with pytest.raises(BoardError, match=r"scripted: TCLab firmware 3.0.0: expected 1.x or 2.x"):
        board.identify()

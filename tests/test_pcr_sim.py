"""PCR runs end to end on the simulated board: real driver, real protocol, compiled controller."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from thermo_casadi.board.faults import Faults
from thermo_casadi.cli import main
from thermo_casadi.errors import ConfigError
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.pcr.runlog import control_samples, read_run_log
from thermo_casadi.session import Session

DT = 0.055
#: 30 cycles with short holds: the whole program in a few seconds of lock-step.
THIRTY = {
    "name": "30 cycles, short holds",
    "stages": [
        {"name": "initial", "steps": [{"name": "denature", "temperature_c": 95, "hold_s": 2}]},
        {
            "name": "cycling",
            "cycles": 30,
            "steps": [
                {"name": "denature", "temperature_c": 95, "hold_s": 1},
                {"name": "anneal", "temperature_c": 55, "hold_s": 1},
                {"name": "extend", "temperature_c": 72, "hold_s": 1},
            ],
        },
        {"name": "final", "steps": [{"name": "hold", "temperature_c": 50, "hold_s": 0}]},
    ],
}


@pytest.fixture(scope="module")
def prepared(tmp_path_factory: pytest.TempPathFactory):
    """The default controller, compiled once for the module."""
    with Session.open("sim") as s:
        return s.prepare(workdir=tmp_path_factory.mktemp("codegen"))


def independent_ramp_rate(t: np.ndarray, y: np.ndarray, y0: float, y1: float) -> float:
    """10-90 % rate by the sample-by-sample definition (first samples past the levels, interpolated)."""

    def cross(level: float) -> float:
        above = (y - level) * np.sign(y1 - y0) >= 0
        k = int(np.argmax(above))
        return t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1])

    return 0.8 * (y1 - y0) / (cross(y0 + 0.9 * (y1 - y0)) - cross(y0 + 0.1 * (y1 - y0)))


@pytest.mark.slow
def test_thirty_cycles_complete_with_holds_inside_the_band(tmp_path: Path, prepared) -> None:
    program = program_from_dict(THIRTY)
    with Session.open("sim") as s:
        result = s.run(program, prepared, out_dir=tmp_path, final_hold_s=2.0)
    assert result.status == "completed"
    full = read_run_log(tmp_path / "log.csv")
    # one row per sample, no gaps, the last two the sample that ended the program and the heater-off
    assert np.allclose(np.diff(full["t_s"]), DT) and full["t_s"][0] == 0.0
    assert list(full["record"][-2:]) == ["end", "heater_off"] and full["voltage_v"][-1] == 0.0
    log = control_samples(full)
    assert result.loop.samples == log["t_s"].size == full["t_s"].size - 2
    # every step ran, in order
    assert int(log["step"].max()) == len(program.flatten()) - 1
    assert np.all(np.diff(log["step"]) >= 0)
    # hold timers start inside the band
    holds = [
        e
        for e in map(json.loads, (tmp_path / "events.jsonl").read_text().splitlines())
        if e["event"] == "hold_start"
    ]
    assert len(holds) == len(program.flatten())
    targets = {s.index: s.temperature_c for s in program.flatten()}
    assert all(abs(h["temperature_c"] - targets[h["step"]]) <= 0.5 for h in holds)
    # metrics from the log agree with an independent calculation
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    k = np.flatnonzero(np.diff(log["target_c"]))[3] + 1  # the 4th target change: 95 -> 55 of cycle 2
    end = np.flatnonzero(np.diff(log["target_c"]))[4] + 1
    seg = metrics["transitions"][4]
    assert (seg["from_c"], seg["to_c"]) == (95.0, 55.0)
    t, y = log["t_s"][k:end], log["temperature_c"][k:end]
    assert seg["ramp_c_per_s"] == pytest.approx(independent_ramp_rate(t, y, 95.0, 55.0), rel=1e-9)
    assert seg["overshoot_c"] == pytest.approx(max(0.0, float(np.max(55.0 - y))), abs=1e-12)
    v = log["voltage_v"]
    assert metrics["run"]["heater_v2_s"] == pytest.approx(float(np.sum(v**2) * DT), rel=1e-9)
    # and the default controller meets the paper's figures on the default plant
    assert metrics["run"]["worst_overshoot_c"] <= 0.8
    assert metrics["run"]["mean_heating_c_per_s"] >= 30 and metrics["run"]["mean_cooling_c_per_s"] <= -20


@pytest.mark.parametrize(
    ("faults", "reason"),
    [
        (Faults(stop_answering_at_s=4.0), "lost_board"),
        (Faults(sensor_open_at_s=4.0), "sensor_fault"),
        (Faults(sensor_short_at_s=4.0), "sensor_fault"),
        (Faults(heater_detached_at_s=4.0), "cannot_control"),
        (Faults(reset_at_s=4.0), "board_fault"),
        # line faults from a start time: every request or reply lost, every reply broken, slow replies
        (Faults(drop_prob=1.0, drop_from_s=4.0), "lost_board"),
        (Faults(corrupt_prob=1.0, corrupt_from_s=4.0), "lost_board"),
        (Faults(delay_ms=250, delay_from_s=4.0), "lost_board"),
        # noise before every reply: the parser resynchronises, the run completes
        (Faults(garbage_prob=1.0, garbage_from_s=4.0, garbage_until_s=5.0), None),
    ],
    ids=lambda v: ",".join(Faults.to_dict(v)) if isinstance(v, Faults) else str(v),
)
def test_faults_mid_run_end_safely(tmp_path: Path, prepared, faults: Faults, reason: str | None) -> None:
    program = program_from_dict(
        {"stages": [{"steps": [{"temperature_c": 60, "hold_s": 2}, {"temperature_c": 95, "hold_s": 3}]}]}
    )
    if reason == "cannot_control":  # heater off the chip while heating from 60 to 95 C
        program = program_from_dict(
            {
                "stages": [
                    {"steps": [{"temperature_c": 60, "hold_s": 3.9}, {"temperature_c": 95, "hold_s": 30}]}
                ]
            }
        )
    plots = faults.sensor_open_at_s < 1e9  # one tripped run's report.png; the rest skip the drawing
    with Session.open("sim", faults=faults) as s:
        result = s.run(program, prepared, out_dir=tmp_path, final_hold_s=1.0, plots=plots)
        sim = s.board.simulator
        assert (
            (result.status, result.loop.trip_reason) == ("completed", None)
            if reason is None
            else (
                "tripped",
                reason,
            )
        )
        applied_after_run = sim.firmware.applied_dac()
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    assert all(None not in r.values() for r in rows)  # no torn rows
    t = np.array([float(r["t_s"]) for r in rows])
    assert np.allclose(np.diff(t), DT)  # lock-step: every exchange in its own sample, no gaps
    control = [r for r in rows if not r["record"]]
    if reason is not None:
        assert float(control[-1]["t_s"]) < 4.0 + 2.5  # log up to the fault, no further
    # the trip came within one sample of the fault (not for slow replies: the board thread sleeps
    # on the wall clock, so how many late replies still count depends on the machine's load; the
    # 2.5 s bound above holds for them)
    if reason in ("sensor_fault", "lost_board", "board_fault") and not faults.delay_ms:
        assert float(control[-1]["t_s"]) <= 4.0 + DT + 1e-9
    if reason in ("sensor_fault", "board_fault"):  # the tripping sample is logged, with its flags
        trip = rows[-2]
        assert trip["record"] == "trip" and int(trip["flags"]) != 0
        assert (trip["temperature_c"] == "nan") == (reason == "sensor_fault")
    # the last row: the board's answer to the heater-off (0 V applied), or marked unconfirmed
    last = rows[-1]
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    if last["record"] == "heater_off":
        assert float(last["voltage_v"]) == 0.0 and int(last["dac_code"]) == 0
    else:
        assert last["record"] == "heater_off_unconfirmed" and last["voltage_v"] in ("", "nan")
        assert "heater_off_unconfirmed" in [e["event"] for e in events]
    assert events[0]["event"] == "start"
    if reason in ("sensor_fault", "board_fault", "cannot_control", None):  # the board answered
        assert last["record"] == "heater_off" and applied_after_run == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert (metrics["trip"] or {}).get("reason") == reason and (tmp_path / "report.png").exists() == plots


def test_run_command_end_to_end(
    tmp_path: Path, repo: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # no --out: a new time-stamped folder under ./out/runs/
    code = main(["run", str(repo / "configs" / "pcr" / "paper_fig10.yaml"), "--max-c", "101"])
    assert code == 0
    (out,) = (tmp_path / "out" / "runs").iterdir()
    assert out.name.endswith("_paper_fig10") and not (out / ".lock").exists()  # the lock went with the run
    limits = yaml.safe_load((out / "run.yaml").read_text())["safety_limits"]
    assert limits["from"] == "--max-c" and limits["max_temperature_c"] == 101.0
    text = capsys.readouterr().out
    assert "completed" in text and "compiled C" in text
    metrics = json.loads((out / "metrics.json").read_text())
    run = metrics["run"]
    assert run["worst_overshoot_c"] <= 0.8 and run["worst_error_after_s_c"] <= 0.1
    assert (out / "codegen" / "codegen.json").exists() and (out / "run.yaml").exists()


@pytest.mark.slow
def test_run_reports_achieved_over_minimum_time_and_the_mpc_law(tmp_path: Path, repo: Path) -> None:
    program = repo / "configs" / "pcr" / "paper_fig10.yaml"
    assert (
        main(["run", str(program), "--controller", "mpc", "--out", str(tmp_path / "mpc"), "--no-plots"]) == 0
    )
    metrics = json.loads((tmp_path / "mpc" / "metrics.json").read_text())
    by_pair = {(t["from_c"], t["to_c"]): t for t in metrics["transitions"] if not t["warmup"]}
    # the physical limit of the true plant (model 4 at 3.5 V) for entering +-0.5 C and staying, from
    # its actual state at the change and with the MPC's preview (optimal.actual): after the 10 s hold
    # at 95 C the slow mode is not charged, so 95 -> 55 C takes 1.65 s, not the 2.035 s from the
    # steady state; the heater may start one sample early (preview), so 55 -> 95 C is 1.045 s
    assert metrics["run"]["limits_basis"] == {
        "kind": "true_plant",
        "name": "paper_model4",
        "preview_samples": 51,
        "first_action_samples": -50,
    }
    assert by_pair[(55.0, 95.0)]["min_time_s"] == pytest.approx(1.045, abs=0.06)
    assert by_pair[(95.0, 55.0)]["min_time_s"] == pytest.approx(1.65, abs=0.06)
    for t in by_pair.values():
        assert t["time_ratio"] == pytest.approx(t["settle_s"] / t["min_time_s"])
        assert t["time_ratio"] >= 1.0 - 1e-9  # a true lower bound: nothing settles faster
    run = metrics["run"]
    assert run["worst_time_ratio"] <= 1.25  # the MPC within 1.25x of the limit on every transition
    assert run["worst_overshoot_c"] <= 0.3
    stats = metrics["controller"]
    assert stats["count"] == run["samples"] and stats["failures"] == 0
    # solve times are reported, never asserted here (a loaded machine is slower): the p99 < 10 ms
    # floor is checked by scripts/bench_mpc.py
    assert 0 < stats["median_ms"] <= stats["p99_ms"] <= stats["max_ms"]


@pytest.mark.parametrize(("source", "reason"), [("host", "over_temperature"), ("board", "board_fault")])
def test_over_temperature_trips_on_the_host_or_the_boards_own_cutoff(
    tmp_path: Path, prepared, source: str, reason: str
) -> None:
    from thermo_casadi.board.simconfig import default_sim_config
    from thermo_casadi.runtime.safety import SafetyLimits

    program = program_from_dict({"stages": [{"steps": [{"temperature_c": 95, "hold_s": 20}]}]})
    plant = default_sim_config()
    limits = SafetyLimits()
    if source == "host":
        limits = SafetyLimits(max_temperature_c=80.0)  # below the target: the host must stop it
    else:
        plant = plant.replace(overtemp_c=80.0)  # the board's own latch fires first
    with Session.open("sim", plant=plant) as s:
        if source == "host":  # a target over the host limit is refused before the heater goes on ...
            with pytest.raises(ConfigError, match=r"temperature_c = 95: expected below the host trip limit"):
                s.run(program, prepared, out_dir=tmp_path, safety=limits)
        # ... so to test the interlock itself, the check is skipped
        result = s.run(program, prepared, out_dir=tmp_path, safety=limits, allow_targets_over_limit=True)
        assert result.status == "tripped" and result.loop.trip_reason == reason
        assert s.board.simulator.firmware.applied_dac() == 0
    log = read_run_log(tmp_path / "log.csv")
    assert log["temperature_c"].max() < 80.0 + 3.0  # stopped on the way up, within a sample or two
    assert list(log["record"][-2:]) == ["trip", "heater_off"] and log["voltage_v"][-1] == 0.0


def test_bad_program_is_a_clear_error_and_no_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("stages:\n  - steps:\n      - {temperature_c: 150, hold_s: 5}\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: stages[0].steps[0].temperature_c = 150: outside the chip's safe range" in err
    assert not (tmp_path / "out" / "log.csv").exists()

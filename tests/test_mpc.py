"""The model predictive controller: limits, exact tracking, offset-free, statistics, C code."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.errors import ConfigError
from thermo_casadi.model import paper_model
from thermo_casadi.mpc import DisturbanceKalmanFilter, MpcController, MpcSettings
from thermo_casadi.optimal import q_max
from thermo_casadi.pcr.evaluate import ModelPlantBoard, limit_ratios
from thermo_casadi.pcr.mpc_run import run_mpc_program
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.pcr.runlog import control_samples, read_run_log
from thermo_casadi.pcr.runner import RunSettings

MODEL = paper_model(4)
SETTINGS = RunSettings(final_hold_s=6.0, plots=False)  # report.png: test_pcr_runner.py
PROGRAM_DICT = {
    "name": "mpc test",
    "stages": [
        {"steps": [{"name": "start", "temperature_c": 55, "hold_s": 10}]},
        {
            "cycles": 1,
            "steps": [
                {"name": "denature", "temperature_c": 95, "hold_s": 6},
                {"name": "anneal", "temperature_c": 55, "hold_s": 6},
                {"name": "extend", "temperature_c": 72, "hold_s": 0},
            ],
        },
    ],
}
PROGRAM = program_from_dict(PROGRAM_DICT)


def gain_error(factor: float):
    p = dict(MODEL.params)
    return MODEL.replace(params={**p, "b1": p["b1"] * factor, "b2": p["b2"] * factor}, name=f"gain x{factor}")


def run(tmp_path: Path, plant, settings: MpcSettings | None = None, noise: float = 0.0, program=PROGRAM):
    board = ModelPlantBoard(plant, noise_c=noise, seed=3)
    ctrl = MpcController(MODEL, settings or MpcSettings())
    res = run_mpc_program(program, board, ctrl, tmp_path, SETTINGS)
    assert res.status == "completed", res.loop.trip_detail
    log = control_samples(read_run_log(tmp_path / "log.csv"))  # without the end / heater-off rows
    true = np.asarray(board.true_temperature_c[: log["t_s"].size])
    return res, ctrl, board, log, true


def hold_ends(log: dict, true: np.ndarray, window_s: float = 1.5) -> list[tuple[float, float]]:
    """(target, mean true error) at the end of every hold.

    Before a change the MPC may leave the target by ``hold_tol_c`` to start
    the next transition early, so the window ends one horizon (2.75 s)
    before the change; on the final hold it is the last ``window_s``.
    """
    target = log["target_c"]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(target)) + 1])
    ends = np.append(starts[1:], target.size)
    n_win = round(window_s / SETTINGS.dt_s)
    ahead = MpcSettings().horizon + 1
    out = []
    for a, b in zip(starts, ends, strict=True):
        stop = b if b == target.size else b - ahead
        out.append((float(target[a]), float(np.mean(true[stop - n_win : stop] - target[a]))))
    return out


def test_model_equals_plant_without_noise_tracks_exactly(tmp_path: Path) -> None:
    _, _, _, log, true = run(tmp_path, MODEL)
    for target, err in hold_ends(log, true):
        assert abs(err) < 2e-3, (target, err)
    # every transition comes within 1.25 x its own minimum time, without overshoot
    rows = limit_ratios(log, MODEL, 3.5, 0.1, true_temperature_c=true)
    assert len(rows) == 3
    for row in rows:
        assert row["ratio_true"] is not None and row["ratio_true"] <= 1.25, row
        assert row["overshoot_true_c"] <= 0.05, row
        assert row["hold_error_true_c"] <= 0.05, row


def test_feasible_preview_reference_is_followed_exactly() -> None:
    # a reference the model can follow: its own response to a smooth, in-limits heater profile
    n = 400
    t = np.arange(n) * MODEL.dt_s
    v = 2.2 + 0.6 * np.sin(2 * np.pi * t / 8.0)
    ref = MODEL.simulate(v, x0="steady").temperature_c
    horizon = MpcSettings().horizon
    padded = np.concatenate([ref, np.full(horizon + 2, ref[-1])])
    k = {"i": 0}
    ctrl = MpcController(MODEL, preview=lambda m: list(padded[k["i"] : k["i"] + m]))
    board = ModelPlantBoard(MODEL, start_c=float(ref[0]))
    # as the loop does it: the first exchange applies 0 V, each later one the last command
    y = board.exchange(0.0).temperature_c
    ctrl.reset(y, float(ref[0]))
    v, errors = 0.0, []
    for i in range(n):
        k["i"] = i
        if i > 0:
            y = board.exchange(v).temperature_c
        errors.append(y - ref[i])
        v = ctrl.step(float(padded[i]), y).voltage_v
    # the 0 V of the first sample is a disturbance; once it is corrected the tracking is exact
    assert np.max(np.abs(errors[:5])) > 0.5
    assert np.max(np.abs(errors[40:])) < 0.01


@pytest.mark.parametrize("factor", [1.2, 0.85])
def test_gain_error_of_20_percent_leaves_no_offset(tmp_path: Path, factor: float) -> None:
    _, _, _, log, true = run(tmp_path, gain_error(factor))
    for target, err in hold_ends(log, true):
        assert abs(err) < 0.01, (target, err)
    theta = log["integral"][-1]  # the logged disturbance estimate is the gain error
    assert theta == pytest.approx(factor - 1.0, abs=0.01)


def test_without_the_disturbance_state_the_gain_error_leaves_an_offset(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the check above can fail: pin the disturbance at 0 (no prior, no random walk)
    original = DisturbanceKalmanFilter.reset

    def pinned(self: DisturbanceKalmanFilter, temperature_c: float) -> None:
        original(self, temperature_c)
        self.P[self.n, :] = self.P[:, self.n] = 0.0
        self.Q[self.n, self.n] = 0.0

    monkeypatch.setattr(DisturbanceKalmanFilter, "reset", pinned)
    # 55 and 72 C only (95 C + 20 % would trip the over-temperature interlock), and a
    # wide hold band, or the hold timers would wait for the offset forever
    low = program_from_dict(
        {
            "name": "pinned",
            "hold_band_c": 15.0,
            "stages": [
                {
                    "steps": [
                        {"name": "start", "temperature_c": 55, "hold_s": 5},
                        {"name": "extend", "temperature_c": 72, "hold_s": 0},
                    ]
                }
            ],
        }
    )
    _, _, _, log, true = run(tmp_path, gain_error(1.2), program=low)
    assert min(abs(err) for _, err in hold_ends(log, true)) > 1.0


@pytest.mark.slow
def test_a_different_plant_model_leaves_no_offset(tmp_path: Path) -> None:
    for plant, name in ((paper_model(5), "m5"), (paper_model(3), "m3")):
        _, _, _, log, true = run(tmp_path / name, plant, noise=0.02)
        ends = hold_ends(log, true)
        # a structurally different plant's error depends on the voltage, so each new hold
        # re-learns part of it: small errors at the end of the 6 s holds, none at the end
        for target, err in ends:
            assert abs(err) < 0.25, (plant.name, target, err)
        assert abs(ends[-1][1]) < 0.02, (plant.name, ends[-1])


def test_input_limits_are_never_violated(tmp_path: Path) -> None:
    # noisy measurements: the MPC saturates at every step, in both directions
    _, _, board, log, _ = run(tmp_path, MODEL, noise=0.05)
    v = log["command_v"]
    assert np.all(v >= 0.0) and np.all(v <= 3.5)
    assert np.any(v == 3.5) and np.any(v == 0.0)
    qs = log["q"]
    assert np.all(qs >= 0.0) and np.all(qs <= q_max(MODEL, 3.5) + 1e-9)
    # each command is what the board applied from the next exchange on (no clipping needed)
    applied = np.asarray(board.applied_v[1 : log["t_s"].size])
    assert np.allclose(applied, v[:-1], rtol=0, atol=1e-9)


def test_solve_time_statistics_are_in_the_run_result(tmp_path: Path) -> None:
    res, *_ = run(tmp_path, MODEL, noise=0.02)
    stats = json.loads((tmp_path / "metrics.json").read_text())["controller"]
    assert stats == json.loads(json.dumps(res.metrics["controller"]))
    assert stats["count"] == res.loop.samples and stats["failures"] == 0
    assert 0 < stats["median_ms"] <= stats["p99_ms"] <= stats["max_ms"]
    assert stats["backend"] == "casadi:daqp"
    assert len(res.metrics["hold_starts"]) == 4  # the sequencer's events reached the run folder


def test_kalman_filter_learns_a_gain_error_in_open_loop() -> None:
    plant = gain_error(1.25)
    kf = DisturbanceKalmanFilter(MODEL, "gain", noise_c=0.02, disturbance_rate=0.01, state_noise_c=5e-4)
    board = ModelPlantBoard(plant, noise_c=0.02, seed=5, start_c=55.0)
    q = (55.0 - 25.0) / plant.dc_gain()
    v = float(np.sqrt(2 * q / (1 + np.sqrt(1 + 4 * MODEL.params["p1"] * q))))
    kf.reset(55.0)
    for _ in range(400):
        kf.predict(float(MODEL.q_of_v(v)))
        kf.update(board.exchange(v).temperature_c)
    assert kf.disturbance == pytest.approx(0.25, abs=0.02)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")
@pytest.mark.parametrize("solver", ["daqp"])
def test_generated_c_equals_the_casadi_function(tmp_path: Path, solver: str) -> None:
    ctrl = MpcController(MODEL, MpcSettings(solver=solver, codegen=True), codegen_dir=tmp_path)
    assert ctrl.backend == f"c:{solver}"
    qp = ctrl.qp
    rng = np.random.default_rng(0)
    N = qp.settings.horizon
    for _ in range(20):
        x = MODEL.steady_state(rng.uniform(0.5, 3.4)) * rng.uniform(0.9, 1.1)
        r = np.full(N, rng.uniform(40, 100))
        r[rng.integers(0, N) :] = rng.uniform(40, 100)
        lo = np.full(N, -1e6)
        hi = np.where(rng.random(N) < 0.5, r + 0.05, 1e6)
        p = qp.layout.pack(x, 0.0, rng.uniform(0, 14), qp.q_max, r, np.ones(N), lo, hi)
        z0 = np.zeros(N + 1)
        z_py, *_ = qp.solve(p, z0, np.zeros(N + 1), np.zeros(2 * N))
        z_c, *_ = ctrl._compiled(p, z0, np.zeros(N + 1), np.zeros(2 * N))
        assert np.allclose(z_c, z_py, atol=1e-6, rtol=1e-6)
    ctrl.close()
    assert ctrl.backend == f"casadi:{solver}"


def test_model_at_another_sample_time_is_refused(tmp_path: Path) -> None:
    ctrl = MpcController(MODEL.replace(dt_s=0.1))
    with pytest.raises(ConfigError, match=r"dt_s = 0\.1"):
        run_mpc_program(PROGRAM, ModelPlantBoard(MODEL), ctrl, tmp_path, SETTINGS)


def test_bad_settings_are_clear_errors() -> None:
    with pytest.raises(ConfigError, match=r"mpc\.solver = 'gurobi'"):
        MpcSettings(solver="gurobi")
    with pytest.raises(ConfigError, match=r"mpc\.horizon = 1"):
        MpcSettings(horizon=1)
    with pytest.raises(ConfigError, match="codegen"):
        MpcSettings(solver="osqp", codegen=True)
    with pytest.raises(ConfigError, match=r"mpc\.disturbance = 'output'"):
        MpcSettings(disturbance="output")

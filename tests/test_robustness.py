"""thermo-casadi robustness: sampling, the study's files, replay of the worst chip, Dask vs one process."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from thermo_casadi.cli import main
from thermo_casadi.errors import ConfigError
from thermo_casadi.model import default_model
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.robustness import execute
from thermo_casadi.robustness.controller import resolve_controller
from thermo_casadi.robustness.evaluate import Spec, parse_spec
from thermo_casadi.robustness.spread import (
    batch_from_identification,
    batch_from_spread,
    draw_from_covariance,
    load_fitted_model,
    load_spread,
)
from thermo_casadi.robustness.study import StudySettings, run_study

REPO = Path(__file__).resolve().parents[1]
SHORT = {
    "name": "short",
    "stages": [{"steps": [{"temperature_c": 60, "hold_s": 3.5}, {"temperature_c": 90, "hold_s": 3.5}]}],
}


def _result_json(tmp_path: Path, std_scale: float = 1.0) -> Path:
    """A result.json as ``identify`` writes it: model 4 with correlated standard errors, ambient estimated."""
    m = default_model()
    names = ["a1", "a2", "b1", "b2", "p1", "ambient_c", "x0_e_1"]
    estimated = {**dict(m.params), "ambient_c": 24.8, "x0_e_1": 0.3}
    std = dict(zip(names, np.array([0.03, 0.004, 0.1, 0.03, 0.0004, 0.05, 0.2]) * std_scale, strict=True))
    corr = np.eye(len(names))
    corr[0, 1] = corr[1, 0] = 0.8  # a1 and a2 move together
    corr[2, 3] = corr[3, 2] = -0.5
    corr[1, 3] = corr[3, 1] = 0.3
    assert np.linalg.eigvalsh(corr).min() > 0  # a real covariance
    entry = {
        "name": "m4",
        "structure": m.structure.to_dict(),
        "params": dict(m.params),
        "ambient_c": 24.8,
        "dt_s": 0.055,
        "estimated": estimated,
        "std_all": std,
        "correlation": {"names": names, "matrix": corr.tolist()},
    }
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"models": [entry], "selected": "m4"}), encoding="utf-8")
    return path


def test_covariance_draws_match_the_fit(tmp_path):
    fitted = load_fitted_model(_result_json(tmp_path))
    assert fitted.names == ("a1", "a2", "b1", "b2", "p1", "ambient_c")  # the initial state is not a chip's
    draws = draw_from_covariance(fitted, 10_000, np.random.default_rng(3))
    std = np.sqrt(np.diag(fitted.covariance))
    # 10,000 draws: the mean within 4 standard errors, the covariance within 5 % of each std product
    assert np.all(np.abs(draws.mean(axis=0) - fitted.mean) < 4 * std / 100)
    cov = np.cov(draws.T)
    # each entry within 4 % of the product of the stds (the sampling error is ~1 %)
    np.testing.assert_array_less(np.abs(cov - fitted.covariance), 0.04 * np.outer(std, std))
    assert np.allclose(np.sqrt(np.diag(cov)) / std, 1.0, atol=0.03)
    corr = np.corrcoef(draws.T)
    assert corr[0, 1] == pytest.approx(0.8, abs=0.02) and corr[2, 3] == pytest.approx(-0.5, abs=0.02)


def test_unstable_draws_are_counted_and_not_run(tmp_path):
    # a fit so uncertain that a2 (the product of the poles) often comes out negative
    fitted = load_fitted_model(_result_json(tmp_path, std_scale=80.0))
    n = 300
    batch = batch_from_identification(fitted, n, seed=5)
    draws = draw_from_covariance(fitted, n, np.random.default_rng(5))
    a = draws[:, :2]
    unstable = np.count_nonzero((a[:, 0] <= 0) | (a[:, 1] <= 0))  # 2nd order: stable iff a1, a2 > 0
    assert unstable > 20
    unstable_rejected = [r for r in batch.rejected if r["reason"].startswith("unstable")]
    assert len(unstable_rejected) == unstable
    assert len(batch.chips) + len(batch.rejected) == n
    assert all(c.model.poles().real.max() < 0 for c in batch.chips)


def test_spread_yaml_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("parameters:\n  gain: {relative: 0.1, absolute: 1}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="gain"):
        load_spread(bad)
    bad.write_text("parameters:\n  gian: {relative: 0.1}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="gian"):
        load_spread(bad)
    with pytest.raises(ConfigError, match="hold"):
        parse_spec("hold=abc")


def test_time_scale_and_gain_spread_keep_what_they_should():
    spec = load_spread(REPO / "configs" / "robustness" / "paper_batch.yaml")
    batch = batch_from_spread(spec, 50, seed=1)
    nominal = default_model()
    slow = [c.model.poles().real.max() / nominal.poles().real.max() for c in batch.chips]
    gains = [c.model.dc_gain() / nominal.dc_gain() for c in batch.chips]
    assert min(slow) >= 1 / 1.1 - 1e-9 and max(slow) <= 1 / 0.9 + 1e-9  # poles / k, k in [0.9, 1.1]
    assert min(gains) >= 0.92 - 1e-9 and max(gains) <= 1.08 + 1e-9
    assert len({c.seed for c in batch.chips}) == 50  # each chip its own noise stream


def _small_study(tmp_path, name, workers, chunk_size=2, n=6):
    spec = load_spread(REPO / "configs" / "robustness" / "paper_batch.yaml")
    batch = batch_from_spread(spec, n, seed=2)
    recipe = resolve_controller("default")
    settings = StudySettings(spec=Spec(), workers=workers, chunk_size=chunk_size, plots=False)
    out = tmp_path / name
    run_study(recipe, program_from_dict(SHORT), batch, out, settings, seed=2, log=lambda _: None)
    return _study_files(out)


def _study_files(out: Path) -> dict:
    """``robustness.json`` with the streamed ``samples.jsonl`` records as its ``samples``."""
    data = json.loads((out / "robustness.json").read_text(encoding="utf-8"))
    lines = (out / data["samples_file"]).read_text(encoding="utf-8").splitlines()
    return {**data, "samples": [json.loads(line) for line in lines]}


def test_interrupted_study_keeps_a_partial_json(tmp_path, monkeypatch):
    calls = []
    real = execute.run_chunk

    def flaky(task, shipment=None):
        calls.append(task)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(task, shipment)

    monkeypatch.setattr(execute, "run_chunk", flaky)
    with pytest.raises(KeyboardInterrupt):
        _small_study(tmp_path, "partial", workers=1)
    data = _study_files(tmp_path / "partial")
    assert data["complete"] is False and data["samples_run"] == 2
    assert [s["index"] for s in data["samples"]] == [0, 1]
    assert all("parameters" in s and "b2" in s["parameters"] for s in data["samples"])


@pytest.mark.slow
def test_dask_two_workers_give_the_same_json_as_one_process(tmp_path):
    pytest.importorskip("dask.distributed")
    one = _small_study(tmp_path, "one", workers=1)
    two = _small_study(tmp_path, "two", workers=2)
    assert one["execution"]["mode"] == "single-process" and two["execution"]["mode"] == "dask"
    assert two["execution"]["workers"] == 2 and two["execution"]["chunks"] == 3
    assert two["execution"]["shipped"] is True  # the loop went to the workers as bytes
    assert two["execution"]["threads"].startswith("pinned to 1 in 2 workers")
    for d in (one, two):
        d.pop("execution")
        d["worst"].pop("plant_file")  # in each run's own folder
    assert one == two


@pytest.mark.slow
def test_worst_chip_replays_with_run_plant(tmp_path, capsys):
    program = tmp_path / "short.yaml"
    program.write_text(yaml.safe_dump(SHORT), encoding="utf-8")
    out = tmp_path / "rob"
    code = main(
        [
            "robustness",
            "--spread",
            str(REPO / "configs" / "robustness" / "paper_batch.yaml"),
            "--program",
            str(program),
            "--samples",
            "8",
            "--seed",
            "4",
            "--workers",
            "1",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    for name in ("robustness.json", "summary.txt", "robustness.png", "worst_plant.yaml"):
        assert (out / name).is_file()
    data = _study_files(out)
    replay_dir = tmp_path / "replay"
    worst = next(s for s in data["samples"] if s["index"] == data["worst"]["index"])
    summary = (out / "summary.txt").read_text(encoding="utf-8")
    assert "in spec:" in summary
    # the worst chip's figures to 0.01 C, as every other figure of the summary
    figure = r"(-?\d+\.\d\d C|none)"
    assert re.search(rf"worst chip: \d+ \(overshoot {figure}, hold error {figure},", summary)
    assert (
        main(
            [
                "run",
                str(program),
                "--plant",
                str(out / "worst_plant.yaml"),
                "--out",
                str(tmp_path / "replay"),
                "--no-plots",
            ]
        )
        == 0
    )
    replay = json.loads((replay_dir / "metrics.json").read_text(encoding="utf-8"))["run"]
    assert replay["worst_overshoot_c"] == pytest.approx(worst["overshoot_c"], abs=1e-6)
    assert replay["worst_error_after_s_c"] == pytest.approx(worst["hold_error_c"], abs=1e-6)
    assert replay["samples"] == worst["samples"]


def test_robust_gains_take_the_grid_point_with_the_most_chips_in_spec():
    from thermo_casadi.robustness.tuning import robust_gains, score_gains

    spec = load_spread(REPO / "configs" / "robustness" / "paper_batch.yaml")
    chips = batch_from_spread(spec, 6, seed=3).chips
    program = program_from_dict(SHORT)
    recipe = resolve_controller("default")
    # a PI 20x too weak cannot remove a chip's model error within 3 s; twice the ITSE gain can
    tuned, points = robust_gains(
        recipe, chips, program, Spec(), kc_factors=(0.05, 2.0), ti_factors=(1.0,), log=lambda _: None
    )
    weak, strong = points
    assert weak.fraction_in_spec < strong.fraction_in_spec
    assert tuned.gains == {"kc": strong.kc, "ti_s": strong.ti_s}
    assert score_gains(tuned, chips, program, Spec(), strong.kc, strong.ti_s) == strong


def test_tune_runs_its_grid_as_one_batch_and_scores_as_one_batch_per_gain_pair(monkeypatch):
    """``--tune``'s grid as a batch dimension: the table and the chosen gains of one batch per gain pair."""
    from thermo_casadi.robustness import tuning
    from thermo_casadi.robustness.batch import simulate_batch
    from thermo_casadi.robustness.controller import build_from_recipe
    from thermo_casadi.robustness.evaluate import chip_figures

    monkeypatch.setattr(tuning, "GRID_BATCH", 10)  # 5 chips: two gain pairs a batch, three batches
    spec = Spec()
    chips = batch_from_spread(
        load_spread(REPO / "configs" / "robustness" / "paper_batch.yaml"), 5, seed=8
    ).chips
    program = program_from_dict(SHORT)
    recipe = resolve_controller("default")
    kc_factors, ti_factors = (0.5, 1.0, 2.5), (0.8, 1.3)
    tuned, points = tuning.robust_gains(
        recipe, chips, program, spec, kc_factors=kc_factors, ti_factors=ti_factors, log=lambda _: None
    )
    law = build_from_recipe(recipe)
    kc0, ti0 = recipe.gains["kc"], recipe.gains["ti_s"]
    expected = []
    for fk in kc_factors:
        for ft in ti_factors:  # the path before: one batch of the chips per gain pair, every column
            kc, ti = kc0 * fk, ti0 * ft
            result = simulate_batch(law, chips, program, params=tuning.gains_params(recipe, law, kc, ti))
            figures = [chip_figures(result.log(i), result.status[i], spec, {}) for i in range(result.n)]
            worst = [
                max(
                    (f["overshoot_c"] or 0.0) / 0.8,
                    (f["hold_error_c"] if f["hold_error_c"] is not None else 1e3) / 0.1,
                )
                for f in figures
            ]
            fraction = float(np.mean([f["in_spec"] for f in figures]))
            expected.append(tuning.GridPoint(kc, ti, fraction, float(np.mean(worst))))
    assert points == expected
    assert len({p.fraction_in_spec for p in points}) > 1  # the gains matter on this grid
    best = max(expected, key=lambda p: (p.fraction_in_spec, -p.mean_worst_ratio))
    assert tuned.gains == {"kc": best.kc, "ti_s": best.ti_s}


def test_a_programs_spec_is_the_base_the_command_line_overrides():
    program = program_from_dict({**SHORT, "spec": {"max_overshoot_c": 0.5, "hold_after_s": 4}})
    spec = parse_spec("hold=0.2", Spec(**dict(program.spec)))
    assert spec == Spec(max_overshoot_c=0.5, max_hold_error_c=0.2, hold_after_s=4.0)
    with pytest.raises(ConfigError, match=r"spec\.overshoot"):
        program_from_dict({**SHORT, "spec": {"overshoot": 0.5}})

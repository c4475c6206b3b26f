"""Identification jobs and the ``identify`` command: validation, selection, outputs."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import yaml
from identify_helpers import model4, simulated_dataset

from thermo_casadi.cli import main
from thermo_casadi.dataset import write_dataset
from thermo_casadi.errors import ConfigError
from thermo_casadi.identify.fit import fit
from thermo_casadi.identify.job import Selection, load_job, run_job, select_model
from thermo_casadi.identify.synthetic import ClosedLoopSettings, closed_loop_dataset
from thermo_casadi.model import load_model


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    truth = model4()
    write_dataset(simulated_dataset(truth, n=1500, seed=61, noise_c=0.05), d / "est.csv")
    write_dataset(simulated_dataset(truth, n=1500, seed=62, noise_c=0.05), d / "val.csv")
    return d


def _job(path, **overrides):
    job = {
        "datasets": {"estimation": ["est.csv"], "validation": ["val.csv"]},
        "structures": [
            {"name": "m3", "n": 2, "m": 1, "input": "v2"},
            {"name": "m4", "n": 2, "m": 2, "input": "v2"},
            {"name": "m5", "n": 2, "m": 3, "input": "v2"},
        ],
        "solver": "lm",
        "initial_state": "steady",
        "ambient_c": "estimate",
    }
    job.update(overrides)
    path.write_text(yaml.safe_dump(job), encoding="utf-8")
    return path


@pytest.mark.slow  # three fits and seven PNGs (~5 s on an idle core)
def test_job_fits_every_structure_selects_the_simplest_good_one_and_writes_result_json(data_dir, tmp_path):
    job = load_job(_job(data_dir / "job.yaml"))
    out = tmp_path / "out"
    res = run_job(job, out)
    assert res.selected == "m4"  # m5 is within 5 % of m4 with one more parameter; m3 is far worse
    doc = json.loads((out / "result.json").read_text())
    assert doc["selected"] == "m4"
    entry = doc["models"][1]
    for key in (
        "name",
        "structure",
        "params",
        "std",
        "ise",
        "fit_percent",
        "rmse_c",
        "aic",
        "solver",
        "wall_s",
    ):
        assert key in entry
    assert entry["structure"] == {"n": 2, "m": 2, "input": "v2", "zero": True}
    assert set(entry["std"]) == set(entry["params"]) == {"a1", "a2", "b1", "b2", "p1"}
    assert entry["solver"]["name"] == "lm" and entry["solver"]["converged"]
    assert entry["validation"][0]["name"] == "val.csv"
    truth = model4()
    saved = load_model(out / "models" / "m4.yaml")
    for k, v in truth.params.items():
        assert saved.params[k] == pytest.approx(v, rel=0.05)
    assert (out / "m4_fit.png").stat().st_size > 10_000 and (out / "comparison.png").exists()
    lowest = select_model(res.results, Selection(rule="lowest"))
    assert lowest in ("m4", "m5")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"solvr": "lm"}, "solvr: unknown key (did you mean 'solver'?)"),
        ({"solver": "levenberg"}, "solver = 'levenberg': expected one of lm, gn, ipopt"),
        ({"initial_state": "steddy"}, "did you mean 'steady'"),
        ({"ambient_c": "room"}, "ambient_c = 'room': expected 'estimate' or a number"),
        ({"structures": [{"n": 2, "m": 0}]}, "structures[0].m = 0: expected an integer >= 1"),
        ({"structures": [{"n": 2, "fixed": {"p1": 0.0}}]}, "structures[0].fixed.p1: not a parameter"),
        ({"structures": [{"n": 2, "bounds": {"a1": [3, 1]}}]}, "expected lower < upper"),
        ({"datasets": {"estimation": ["nothere.csv"]}}, "nothere.csv: dataset file not found"),
        ({"selection": {"rule": "best"}}, "selection.rule = 'best': expected one of lowest, simplest"),
        ({"solver_options": {"max_iter": 3}}, "did you mean 'max_iterations'"),
    ],
)
def test_job_mistakes_name_the_file_key_and_value(data_dir, change, message):
    path = _job(data_dir / "bad.yaml", **change)
    with pytest.raises(ConfigError) as err:
        load_job(path)
    assert "bad.yaml" in str(err.value)
    assert message in str(err.value)


def test_cli_without_a_job_file(data_dir, tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(
        [
            "identify",
            "--data",
            str(data_dir / "est.csv"),
            "--structure",
            "n=2,m=2,input=v2,name=m4",
            "--solver",
            "ipopt",
            "--out",
            str(out),
            "--no-plots",  # the job test above checks the PNGs
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "selected: m4" in text and "ISE" in text
    doc = json.loads((out / "result.json").read_text())
    assert doc["models"][0]["solver"]["name"] == "ipopt"
    assert doc["models"][0]["params"]["p1"] == pytest.approx(0.0129, rel=0.05)


def test_cli_reports_a_bad_structure_spec(data_dir, capsys):
    code = main(["identify", "--data", str(data_dir / "est.csv"), "--structure", "n=2,k=3"])
    assert code == 2
    assert "--structure[0].k: unknown key" in capsys.readouterr().err


def test_synthetic_closed_loop_data_is_quantised_and_follows_the_set_point():
    cfg = ClosedLoopSettings(seed=3, duration_s=60.0)
    d = closed_loop_dataset(cfg)
    lsb_v = 5.0 / 4095
    assert abs(d.voltage_v / lsb_v - (d.voltage_v / lsb_v).round()).max() < 1e-9  # 12-bit DAC steps
    assert d.voltage_v.max() <= 3.5 + 1e-12 and d.voltage_v.min() >= 0.0
    lsb_c = 150.0 / 65535
    assert abs(d.temperature_c / lsb_c - (d.temperature_c / lsb_c).round()).max() < 1e-6  # 16-bit ADC
    sp = d.column("setpoint_c")
    settled = abs(d.temperature_c - sp)[-20:]  # the rough PI gets there by the end of a hold
    assert settled.max() < 3.0
    assert closed_loop_dataset(cfg).temperature_c.tolist() == d.temperature_c.tolist()  # seeded


@pytest.mark.slow
def test_shipped_table1_job_ranks_the_five_structures_as_the_paper_does(repo, tmp_path):
    from dataclasses import replace

    job = replace(load_job(repo / "configs" / "identify" / "paper_table1.yaml"), plots=False)
    res = run_job(job, tmp_path)
    ise = {r.name: r.validation_ise for r in res.results}
    assert all(r.solver.converged for r in res.results), [r.solver for r in res.results]
    # no zero (1) and voltage input (2) far worse; v^2 with a zero (3) good; p1 (4) helps; p2 (5) adds little
    assert ise["m2"] > ise["m1"] > 10 * ise["m3"]
    assert ise["m3"] > 10 * ise["m4"]
    assert abs(ise["m5"] - ise["m4"]) < 0.05 * ise["m4"]
    assert res.selected == "m4"
    truth = job.models[3].structure
    assert truth.param_names == ("a1", "a2", "b1", "b2", "p1")
    m4 = res.results[3]
    for k, v in {"a1": 2.657, "a2": 0.281, "b1": 9.781, "b2": 2.236, "p1": 0.0129}.items():
        assert abs(m4.params[k] - v) < 4 * m4.std[k], k


@pytest.mark.slow
def test_thermal_network_plant_job_ranks_like_the_paper_and_selects_model_4(repo, tmp_path):
    from dataclasses import replace

    job = replace(load_job(repo / "configs" / "identify" / "chip_network_table1.yaml"), plots=False)
    assert job.estimation[0].meta["plant"]["kind"] == "thermal_network"  # made on the simulated board
    res = run_job(job, tmp_path)
    ise = {r.name: r.ise for r in res.results}
    val = {r.name: r.validation_ise for r in res.results}
    assert min(ise["m1"], ise["m2"]) > 10 * ise["m3"]  # no zero / voltage input: far worse
    assert ise["m3"] > 2 * ise["m4"] and val["m3"] > val["m4"]  # p1 helps
    # p2 helps on the estimation data (this plant's gain falls with R(T), which p2 bends towards) ...
    assert ise["m5"] < ise["m4"] < 2 * ise["m5"]
    assert val["m5"] > val["m4"]  # ... but not on the validation data: the paper's reason for model 4
    assert res.selected == "m4"
    assert (tmp_path / "data" / "pi_identification.csv").exists()


def test_experiment_dataset_entries_are_validated(tmp_path):
    path = tmp_path / "job.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "datasets": {"estimation": [{"experiment": {"config": "nothere.yaml"}}]},
                "structures": [{"n": 2}],
            }
        ),
        encoding="utf-8",
    )
    with pytest.raises(ConfigError, match=r"estimation\[0\]\.experiment\.config = 'nothere.yaml'"):
        load_job(path)
    path.write_text(
        yaml.safe_dump({"datasets": {"estimation": [{"experimnt": {}}]}, "structures": [{"n": 2}]}),
        encoding="utf-8",
    )
    with pytest.raises(ConfigError, match="did you mean 'experiment'"):
        load_job(path)


def test_synthetic_table1_job_loads_without_the_board(repo):
    job = load_job(repo / "configs" / "identify" / "paper_table1_synthetic.yaml")
    assert [len(d) for d in job.estimation + job.validation] == [5455, 5455]
    assert job.estimation[0].meta["source"].endswith("closed_loop_dataset")


def test_a_job_fit_stopped_by_the_iteration_limit_is_retried_and_stays_flagged_if_the_retry_stops(
    data_dir, tmp_path
):
    truth = model4()
    far = {k: v * (1.3 if i % 2 == 0 else 0.7) for i, (k, v) in enumerate(truth.params.items())}
    structures = [
        {"name": "auto_start", "n": 2, "m": 2, "input": "v2"},
        {"name": "far_start", "n": 2, "m": 2, "input": "v2", "start": far},
    ]
    path = _job(data_dir / "retry.yaml", structures=structures, solver_options={"max_iterations": 1})
    job = replace(load_job(path), plots=False)
    # without a retry both stop at the limit
    alone = [fit(s.structure, job.estimation, job.options.replace(start=s.start)) for s in job.models]
    assert [r.status for r in alone] == ["max_iterations", "max_iterations"]
    res = run_job(job, tmp_path / "out")
    by_name = {r.name: r for r in res.results}
    # one more run from the end point with 2 iterations converges from the equation-error start ...
    assert by_name["auto_start"].status == "converged"
    assert by_name["auto_start"].metrics["v"] <= alone[0].metrics["v"]
    assert "refitted from there with 2" in by_name["auto_start"].warnings[0]
    # ... but not from 30 % off (5 iterations needed): still flagged
    assert by_name["far_start"].status == "max_iterations"
    assert "refitted" in by_name["far_start"].warnings[0]

"""``structure: network`` in identification job files and ``--structure network`` on the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from identify_helpers import random_steps

from thermo_casadi.board.simconfig import load_sim_config
from thermo_casadi.cli import main
from thermo_casadi.cli.identify_cmd import parse_structure
from thermo_casadi.dataset import Dataset, write_dataset
from thermo_casadi.demo import network_truth
from thermo_casadi.errors import ConfigError
from thermo_casadi.identify.job import load_job, run_job
from thermo_casadi.identify.network_job import NetworkModelSpec
from thermo_casadi.model import load_model
from thermo_casadi.model.network import NetworkModel

PLANT = Path(__file__).resolve().parents[1] / "configs" / "plants" / "chip_network.yaml"
NOISE_C = 0.02


def _truth() -> NetworkModel:
    p = load_sim_config(PLANT).network
    return NetworkModel({**network_truth(p), "R0_ohm": p.R0_ohm, "A": p.A, "B": p.B})


def _record(path: Path, fan: float, n: int, seed: int) -> Path:
    """The true network's response to random voltage steps (fan fixed), plus sensor noise, as a CSV."""
    v = np.r_[np.zeros(5), random_steps(n - 5, seed, low=0.0, high=3.5)]
    y = _truth().simulate(v, fan) + NOISE_C * np.random.default_rng(seed).standard_normal(n)
    t = 0.055 * np.arange(n)
    write_dataset(Dataset(t, v, y, {"fan": np.full(n, fan)}, {"name": path.stem}), path)
    return path


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("network_records")
    return {
        "on": _record(d / "fan_on.csv", 1.0, 700, 1),
        "off": _record(d / "fan_off.csv", 0.0, 500, 2),
        "val": _record(d / "validation.csv", 1.0, 400, 3),
    }


def _job(tmp_path: Path, records: dict[str, Path], structures: list, **top) -> Path:
    body = {
        "name": "net_job",
        "datasets": {
            "estimation": [str(records["on"]), str(records["off"])],
            "validation": [str(records["val"])],
        },
        "initial_state": "zero",
        "structures": structures,
        "plots": False,
        **top,
    }
    path = tmp_path / "job.yaml"
    path.write_text(yaml.safe_dump(body), encoding="utf-8")
    return path


def test_network_job_fits_reports_and_writes_like_a_hammerstein_job(
    tmp_path: Path, records: dict[str, Path]
) -> None:
    job_file = _job(
        tmp_path,
        records,
        [
            {"name": "p2", "n": 2, "m": 1, "input": "v2"},
            {"name": "net", "structure": "network", "bounds": {"fan_factor": [1.0, 3.0]}},
        ],
    )
    job = load_job(job_file)
    assert isinstance(job.models[1], NetworkModelSpec) and job.models[1].name == "net"
    result = run_job(job, tmp_path / "out")
    net = result.results[1]
    truth = _truth().params
    for k, v in net.estimated.items():  # every free parameter recovered, inside 3 standard errors
        assert abs(v - truth[k]) <= 0.05 * abs(truth[k]), (k, v, truth[k])
        assert abs(v - truth[k]) <= 3 * net.std[k] + 1e-9 * abs(truth[k]), (k, v, net.std[k])
    assert net.status == "converged"
    assert result.selected == "net"  # the v^2 model cannot follow the fan switching
    assert "network (7 free)" in result.table and "C2_j_per_k" in result.table
    payload = json.loads((tmp_path / "out" / "result.json").read_text())
    entry = payload["models"][1]
    assert entry["structure"] == {"kind": "network", "free": list(net.estimated)}
    assert entry["status"] == "converged" and entry["validation"][0]["rmse_c"] < 1.5 * NOISE_C
    # models/net.yaml is the controllers' model (the exact P-linearisation), loadable as any model
    controller_model = load_model(tmp_path / "out" / "models" / "net.yaml")
    assert controller_model.structure.input == "power"
    np.testing.assert_allclose(controller_model.dc_gain(), net.power_model().dc_gain(), rtol=1e-9)
    network_yaml = yaml.safe_load((tmp_path / "out" / "models" / "net_network.yaml").read_text())
    assert network_yaml["params"]["C2_j_per_k"] == pytest.approx(net.estimated["C2_j_per_k"])


def test_fixed_parameters_leave_the_free_list_and_a_fixed_ambient_holds(
    tmp_path: Path, records: dict[str, Path]
) -> None:
    job = load_job(
        _job(
            tmp_path,
            records,
            [
                {
                    "name": "net",
                    "structure": "network",
                    "fixed": {"fan_factor": 1.5},
                    "initial_state": "estimate",
                }
            ],
            ambient_c=25.0,
        )
    )
    spec = job.models[0]
    assert "fan_factor" not in spec.spec.free and spec.spec.fixed == {"fan_factor": 1.5}
    resolved = spec.resolved(job.options.initial_state, True, job.options.ambient_c, 50)
    assert resolved.initial_state == "estimate" and resolved.fixed["ambient_c"] == 25.0
    assert "ambient_c" not in resolved.free and resolved.max_iterations == 50


def test_fan_in_one_state_only_is_flagged_unidentifiable_with_the_fix(
    tmp_path: Path, records: dict[str, Path]
) -> None:
    job_file = _job(tmp_path, records, [{"name": "net", "structure": "network"}])
    body = yaml.safe_load(job_file.read_text())
    body["datasets"]["estimation"] = [str(records["on"])]
    job_file.write_text(yaml.safe_dump(body))
    net = run_job(load_job(job_file), tmp_path / "out").results[0]
    assert "unidentifiable" in net.flags
    assert any(
        "every record has the fan on" in w and "separates C1, C2, G12, G1a, G2a" in w for w in net.warnings
    )


@pytest.mark.parametrize(
    ("entry", "top", "expected"),
    [
        ({"structure": "netwrk"}, {}, "structures[0].structure = 'netwrk': expected network"),
        ({"structure": "network", "fre": ["C1_j_per_k"]}, {}, "did you mean 'free'"),
        ({"structure": "network", "free": ["C3_j_per_k"]}, {}, "'C3_j_per_k' is not a network parameter"),
        (
            {"structure": "network", "free": ["C1_j_per_k"], "fixed": {"C1_j_per_k": 1e-3}},
            {},
            "C1_j_per_k are in both",
        ),
        ({"structure": "network", "bounds": {"fan_factor": [3, 1]}}, {}, "expected lower < upper"),
        ({"structure": "network", "bounds": {"R0_ohm": [40, 60]}}, {}, "R0_ohm not estimated"),
        (
            {"structure": "network", "bounds": {"fan_factor": [1, 2]}, "start": {"fan_factor": 2.5}},
            {},
            "start.fan_factor = 2.5: expected a value within its bounds",
        ),
        ({"structure": "network", "initial_state": "steady"}, {}, "expected one of zero, estimate"),
        ({"structure": "network", "substeps": 0}, {}, "structures[0].substeps"),
        ({"structure": "network"}, {"solver": "ipopt"}, "solver = 'ipopt': expected lm"),
    ],
)
def test_bad_network_entries_are_one_line_config_errors(
    tmp_path: Path, records: dict[str, Path], entry: dict, top: dict, expected: str
) -> None:
    job_file = _job(tmp_path, records, [entry], **top)
    with pytest.raises(ConfigError) as err:
        load_job(job_file)
    message = str(err.value)
    assert expected in message and str(job_file) in message and "\n" not in message


def test_structure_flag_network_fixes_named_parameters() -> None:
    spec = parse_structure("network,name=net,fan_factor=1.5,initial_state=estimate,substeps=2")
    assert isinstance(spec, NetworkModelSpec) and spec.name == "net"
    assert spec.spec.fixed == {"fan_factor": 1.5} and "fan_factor" not in spec.spec.free
    assert spec.initial_state == "estimate" and spec.spec.substeps == 2
    free = parse_structure("network,free=C1_j_per_k+C2_j_per_k")
    assert free.spec.free == ("C1_j_per_k", "C2_j_per_k")
    with pytest.raises(ConfigError, match=r"unknown key 'fan_facto'.*did you mean 'fan_factor'"):
        parse_structure("network,fan_facto=1.5")
    with pytest.raises(ConfigError, match=r"fan_factor = 'high': expected a number"):
        parse_structure("network,fan_factor=high")


def test_cli_structure_network_runs_and_refuses_other_solvers(
    tmp_path: Path, records: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    data = ["--data", str(records["on"]), str(records["off"]), "--validation", str(records["val"])]
    common = [*data, "--initial-state", "zero", "--no-plots", "--out", str(tmp_path / "cli")]
    assert main(["identify", *common, "--structure", "network,name=net,initial_state=zero"]) == 0
    out = capsys.readouterr().out
    assert "network (7 free)" in out and "selected: net" in out
    assert (tmp_path / "cli" / "models" / "net_network.yaml").exists()
    assert main(["identify", *common, "--structure", "network", "--solver", "ipopt"]) == 2
    err = capsys.readouterr().err
    assert "--solver ipopt: expected lm with a network structure" in err

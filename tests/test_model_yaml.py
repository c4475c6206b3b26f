"""Model YAML: round trip, shipped paper models, and clear errors for bad files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from thermo_casadi.errors import ConfigError
from thermo_casadi.model import TABLE1, load_model, paper_model, save_model

GOOD = {
    "name": "chip7",
    "source": "step test 2026-12-01",
    "structure": {"n": 2, "m": 2, "input": "v2", "zero": True},
    "params": {"a1": 2.657, "a2": 0.281, "b1": 9.781, "b2": 2.236, "p1": 0.0129},
    "ambient_c": 24.5,
    "dt_s": 0.055,
}


def write(tmp_path: Path, data: dict, name: str = "m.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_round_trip(tmp_path: Path) -> None:
    model = load_model(write(tmp_path, GOOD))
    again = load_model(save_model(model, tmp_path / "sub" / "again.yaml"))
    assert again == model
    assert again.name == "chip7" and again.ambient_c == 24.5 and again.source == GOOD["source"]


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_shipped_paper_configs_match_table1(repo: Path, number: int) -> None:
    model = load_model(repo / "configs" / "models" / f"paper_table1_model{number}.yaml")
    structure, params, _ = TABLE1[number]
    assert model.structure == structure
    assert dict(model.params) == params
    assert model == paper_model(number)


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (
            lambda d: d.update(parms=d.pop("params")),
            r"m\.yaml: parms: unknown key \(did you mean 'params'\?\)",
        ),
        (lambda d: d["params"].pop("b2"), r"m\.yaml: params: missing b2"),
        (lambda d: d["structure"].update(n=0), r"m\.yaml: structure\.n = 0: expected an integer >= 1"),
        (lambda d: d.update(dt_s=-0.01), r"m\.yaml: dt_s = -0\.01: expected a finite number > 0"),
        (
            lambda d: d["params"].update(p2=0.001),
            r"m\.yaml: params: unexpected p2 -- structure .* has 5 parameters",
        ),
        (lambda d: d["structure"].update(input="v3"), r"structure\.input = 'v3': expected one of v2, v"),
        (lambda d: d["params"].update(a1="fast"), r"m\.yaml: params\.a1 = 'fast': expected a finite number"),
        (lambda d: d["structure"].update(zero="yes"), r"structure\.zero = 'yes': expected true or false"),
        (lambda d: d.pop("structure"), r"m\.yaml: structure: required key is missing"),
    ],
)
def test_bad_yaml_names_file_key_and_value(tmp_path: Path, change, pattern: str) -> None:
    data = yaml.safe_load(yaml.safe_dump(GOOD))
    change(data)
    with pytest.raises(ConfigError, match=pattern):
        load_model(write(tmp_path, data))


def test_fixed_zero_coefficients_may_only_be_listed_as_zero(tmp_path: Path) -> None:
    data = {"structure": {"n": 2, "zero": False}, "params": {"a1": 1.0, "a2": 0.2, "b1": 0, "b2": 1.0}}
    assert load_model(write(tmp_path, data)).structure.param_names == ("a1", "a2", "b2")
    data["params"]["b1"] = 0.5
    with pytest.raises(ConfigError, match=r"params\.b1 = 0\.5: fixed at 0 by 'zero: false'"):
        load_model(write(tmp_path, data))


def test_missing_file_and_broken_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.yaml: file not found"):
        load_model(tmp_path / "nope.yaml")
    bad = tmp_path / "broken.yaml"
    bad.write_text("structure: {n: 2\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml: not valid YAML"):
        load_model(bad)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"list\.yaml: the top level must be a mapping"):
        load_model(listy)

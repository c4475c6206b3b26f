"""The command line: help everywhere, version, and the model commands end to end."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi import __version__
from thermo_casadi.cli import build_parser, main
from thermo_casadi.dataset import read_dataset


def _all_subcommand_paths(parser: argparse.ArgumentParser, prefix: tuple = ()) -> list[tuple]:
    paths = [prefix]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                paths += _all_subcommand_paths(sub, (*prefix, name))
    return paths


@pytest.mark.parametrize("path", _all_subcommand_paths(build_parser()), ids=" ".join)
def test_help_on_every_subcommand(path: tuple, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*path, "--help"])
    assert exc.value.code == 0
    assert "usage: thermo-casadi" in capsys.readouterr().out


def test_version(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["--version"])
    assert __version__ in capsys.readouterr().out


def test_model_show_prints_poles_zeros_and_gain(capsys: pytest.CaptureFixture) -> None:
    assert main(["model", "show"]) == 0
    out = capsys.readouterr().out
    assert "paper_table1_model4" in out and "-0.1103, -2.547" in out and "-0.2286" in out
    assert main(["model", "show", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["dc_gain_c_per_q"] == pytest.approx(7.9573, abs=1e-4)


def test_model_step_writes_csv_png_json(tmp_path: Path, repo: Path) -> None:
    model = repo / "configs" / "models" / "paper_table1_model3.yaml"
    assert main(["model", "step", str(model), "--volts", "1", "3", "--out", str(tmp_path)]) == 0
    ds = read_dataset(tmp_path / "step.csv")
    assert ds.voltage_v[0] == 1 and ds.voltage_v[-1] == 3
    # model 3: DC gain 1.666/0.195 per V^2, from 25 C + gain*1 towards 25 + gain*9
    gain = 1.666 / 0.195
    assert ds.temperature_c[0] == pytest.approx(25 + gain, rel=1e-9)
    assert np.all(np.diff(ds.temperature_c) >= -1e-12)
    summary = json.loads((tmp_path / "step.json").read_text())
    assert summary["steady_final_c"] == pytest.approx(25 + 9 * gain)
    assert (tmp_path / "step.png").stat().st_size > 10_000


def test_user_errors_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("structure: {n: 0}\nparams: {}\n")
    assert main(["model", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: structure.n = 0: expected an integer >= 1" in err

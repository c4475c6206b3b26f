"""One controller over a spread of TCLab units: drawing the units, judging each, the robustness command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from thermo_casadi.board.tclab_plant import TCLabParams
from thermo_casadi.errors import ConfigError
from thermo_casadi.pcr.program import load_program
from thermo_casadi.robustness.evaluate import Spec
from thermo_casadi.robustness.tclab_spread import (
    draw_units,
    is_tclab_spread,
    load_tclab_spread,
    resolve_tclab_law,
    unit_figures,
)

REPO = Path(__file__).resolve().parent.parent
UNITS = REPO / "configs" / "robustness" / "tclab_units.yaml"
PROGRAM = REPO / "configs" / "pcr" / "tclab_30_50_40.yaml"


def spread_file(tmp_path: Path, parameters: str) -> Path:
    path = tmp_path / "spread.yaml"
    path.write_text(f"plant: {REPO / 'configs' / 'plants' / 'tclab.yaml'}\nparameters:\n{parameters}")
    return path


def test_units_are_drawn_around_the_base_with_their_own_noise_seed():
    """Seeded draws within the spread (relative as factors, absolute as offsets); each unit its own seed."""
    spread = load_tclab_spread(UNITS)
    units, rejected = draw_units(spread, 50, seed=3)
    again, _ = draw_units(spread, 50, seed=3)
    assert units == again and not rejected
    base = TCLabParams()
    assert all(abs(u.alpha1_w_per_pct / base.alpha1_w_per_pct - 1) <= 0.15 + 1e-12 for u in units)
    assert all(abs(u.ambient_c - base.ambient_c) <= 3.0 + 1e-12 for u in units)
    assert len({u.seed for u in units}) == 50
    assert max(u.tau_sensor_s for u in units) > base.tau_sensor_s > min(u.tau_sensor_s for u in units)


def test_draws_the_plant_file_refuses_are_counted_not_run(tmp_path):
    """An emissivity pushed above 1 is refused with the plant file's reason."""
    spread = load_tclab_spread(spread_file(tmp_path, "  emissivity: {absolute: 0.5}\n"))
    units, rejected = draw_units(spread, 40, seed=0)
    assert rejected and len(units) + len(rejected) == 40
    assert all(u.emissivity <= 1.0 for u in units)
    assert "emissivity" in rejected[0]["reason"]


def test_an_unknown_spread_parameter_is_one_line(tmp_path):
    """A parameter the TCLab plant has not: one line naming it and the allowed ones."""
    with pytest.raises(ConfigError) as err:
        load_tclab_spread(spread_file(tmp_path, "  gain: {relative: 0.1}\n"))
    assert "gain" in str(err.value) and "alpha1_w_per_pct" in str(err.value) and "\n" not in str(err.value)


def test_a_stronger_heater_overshoots_more():
    """The per-unit figures tell units apart: heater 1 at +40 % power overshoots more than nominal."""
    law, _ = resolve_tclab_law(None)
    program = load_program(PROGRAM)
    spec = Spec(**dict(program.spec))
    nominal = unit_figures(TCLabParams(), law, program, spec)
    strong = unit_figures(
        TCLabParams(alpha1_w_per_pct=1.4 * TCLabParams().alpha1_w_per_pct), law, program, spec
    )
    assert nominal["in_spec"] and nominal["settled"]
    assert strong["overshoot_c"] > nominal["overshoot_c"]


def test_robustness_command_runs_a_tclab_spread(tmp_path):
    """thermo-casadi robustness --spread (a TCLab spread): per-unit rows, the fraction in spec, two files."""
    assert is_tclab_spread(UNITS)
    assert not is_tclab_spread(REPO / "configs" / "robustness" / "paper_batch.yaml")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "thermo_casadi",
            "robustness",
            "--spread",
            str(UNITS),
            "--samples",
            "2",
            "--seed",
            "1",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "robustness.json").read_text())
    assert result["kind"] == "tclab" and len(result["units"]) == 2
    for unit in result["units"]:
        assert [s["to_c"] for s in unit["steps"]] == [30.0, 50.0, 40.0]
        assert set(unit) >= {"parameters", "overshoot_c", "hold_error_c", "in_spec", "settled"}
    assert result["fraction_in_spec"] == sum(u["in_spec"] for u in result["units"]) / 2
    assert "in spec:" in (tmp_path / "summary.txt").read_text()


def test_the_room_read_at_rest_keeps_a_warm_unit_from_overshooting():
    """26 C room: the model's 23.3 C makes the first step overshoot; T1 read at rest as the room does not."""
    law, _ = resolve_tclab_law(None)
    program = load_program(PROGRAM)
    spec = Spec(**dict(program.spec))
    warm = TCLabParams(ambient_c=26.0)
    model_room = unit_figures(warm, law, program, spec, ambient_from_rest=False)
    read_room = unit_figures(warm, law, program, spec)
    assert model_room["steps"][0]["overshoot_c"] > 0.5
    assert read_room["steps"][0]["overshoot_c"] < model_room["steps"][0]["overshoot_c"] - 0.2
    assert read_room["in_spec"]

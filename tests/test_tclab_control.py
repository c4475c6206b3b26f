"""The TCLab model and default controller: tune, codegen, and holding a program on the emulator."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.board.tclab_board import open_tclab
from thermo_casadi.control.gainsfile import read_gains_json
from thermo_casadi.control.law import feedforward_horizon
from thermo_casadi.control.presets import law_from_gains
from thermo_casadi.errors import ConfigError
from thermo_casadi.model import load_model
from thermo_casadi.pcr.program import load_program
from thermo_casadi.robustness.tclab_loop import run_program

REPO = Path(__file__).resolve().parent.parent
GAINS = REPO / "configs" / "tune" / "tclab_gains.json"
MODEL = REPO / "configs" / "models" / "tclab_heater1.yaml"
PROGRAM = REPO / "configs" / "pcr" / "tclab_30_50_40.yaml"


def tclab_law():
    """The shipped TCLab default controller: the default preset with the shipped gains, heater 0..100 %."""
    gains, model = read_gains_json(GAINS)
    return law_from_gains("default", model, gains, 100.0)


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "thermo_casadi", *args], capture_output=True, text=True, cwd=REPO
    )


def test_default_controller_holds_each_set_point_on_the_emulator():
    """Lock-step emulator, default plant: 30 -> 50 -> 40 C, each held within +-0.5 C, overshoot under 1 C."""
    with open_tclab("tclabsim://?boot_s=0", boot_wait_s=0.0) as lab:
        run = run_program(lab, tclab_law(), load_program(PROGRAM))
    assert [s["to_c"] for s in run.steps] == [30.0, 50.0, 40.0]
    assert run.all_settled  # each step came inside +-0.5 C and stayed there to the end of its 10 min hold
    for step in run.steps:
        assert step["settle_s"] < 600.0
        assert step["hold"]["max_abs_error_c"] <= 0.5
    assert run.late_error_c(after_s=120.0) <= 0.5  # the program's spec: from 2 min into each hold
    assert run.worst_overshoot_c <= 1.0
    heater = run.log["heater_pct"]
    assert heater.min() >= 0.0 and heater.max() <= 100.0
    assert np.mean(heater[-300:]) == pytest.approx((40.0 - 23.0) / load_model(MODEL).dc_gain(), rel=0.15)


def test_the_default_does_not_ring_on_the_tclabs_sampling_zero():
    """The TCLab model's sampling zero (-0.98) is not cancelled: heater 1 does not flap 0 % / 100 %.

    A one-sample inversion cancelled it, and heater 1 alternated between its limits every second
    for about two minutes after each step while T1 looked smooth.
    """
    assert feedforward_horizon(load_model(MODEL)) == 2
    for name in ("model1", "model2", "model3", "model4", "model5"):  # the chip keeps its law
        assert feedforward_horizon(load_model(REPO / "configs" / "models" / f"paper_table1_{name}.yaml")) == 1
    with open_tclab("tclabsim://?boot_s=0", boot_wait_s=0.0) as lab:
        run = run_program(lab, tclab_law(), load_program(PROGRAM))
    swing = np.diff(run.log["heater_pct"])
    # a flap: a swing of more than 20 % followed by one of more than 20 % the other way
    flaps = np.count_nonzero(
        (np.abs(swing[1:]) > 20.0) & (np.abs(swing[:-1]) > 20.0) & (swing[1:] * swing[:-1] < 0)
    )
    assert flaps <= 2, f"{flaps} flaps of heater 1 (the one-sample inversion made 45)"


def test_the_chip_reference_filter_overshoots_a_tclab():
    """Why the gains carry reference_tau_s: with the chip's 0.1 s reference the same gains overshoot."""
    gains, model = read_gains_json(GAINS)
    law = law_from_gains("default", model, {**gains, "reference_tau_s": 0.1}, 100.0)
    with open_tclab("tclabsim://?boot_s=0", boot_wait_s=0.0) as lab:
        run = run_program(lab, law, load_program(PROGRAM))
    assert run.worst_overshoot_c > 1.0


def test_the_identified_model_tracks_the_emulator():
    """The shipped model (heater 1 % in, T1 out) predicts heater steps on the emulator within 0.5 C."""
    model = load_model(MODEL)
    assert model.structure.input == "v" and model.structure.m == 1 and model.dt_s == 1.0
    q = np.r_[np.full(600, 35.0), np.full(600, 15.0)]
    with open_tclab("tclabsim://?boot_s=0", boot_wait_s=0.0) as lab:
        t1 = np.array([lab.sample(float(v), 0.0).t1_c for v in q])
    predicted = model.simulate(q, x0="zero").temperature_c  # the record's row k: q_k sent, T1 read
    assert np.sqrt(np.mean((predicted - t1) ** 2)) < 0.5


def test_tune_reproduces_the_shipped_gains(tmp_path):
    """thermo-casadi tune configs/tune/tclab.yaml gives the shipped gains and writes the reference filter."""
    out = cli("tune", "configs/tune/tclab.yaml", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    got = json.loads((tmp_path / "gains.json").read_text())
    shipped = json.loads(GAINS.read_text())
    assert got["kc"] == pytest.approx(shipped["kc"], rel=1e-4)
    assert got["ti_s"] == pytest.approx(shipped["ti_s"], rel=1e-4)
    assert got["reference_tau_s"] == shipped["reference_tau_s"] == 30.0


def test_codegen_builds_the_tclab_controller(tmp_path):
    """thermo-casadi codegen configs/codegen/tclab.yaml: C code of the default preset at 0..100 %."""
    out = cli("codegen", "configs/codegen/tclab.yaml", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    manifest = json.loads((tmp_path / "codegen.json").read_text())
    assert manifest["options"]["reference_tau_s"] == 30.0
    assert manifest["v_max_v"] == 100.0 and manifest["dt_s"] == 1.0
    assert manifest["check"]["max_abs_difference"] <= 1e-9


def test_gains_reference_filter_reaches_the_law_unless_overridden():
    """law_from_gains takes reference_tau_s from gains.json; an explicit option wins."""
    gains, model = read_gains_json(GAINS)
    assert law_from_gains("default", model, gains, 100.0).options.reference_tau_s == 30.0
    assert law_from_gains("default", model, gains, 100.0, reference_tau_s=5.0).options.reference_tau_s == 5.0
    plain = {k: v for k, v in gains.items() if k != "reference_tau_s"}
    assert law_from_gains("default", model, plain, 100.0).options.reference_tau_s == 0.1


def test_a_bad_reference_filter_in_gains_json_is_one_line(tmp_path):
    """reference_tau_s that is not a positive number: one line naming the file and key."""
    bad = json.loads(GAINS.read_text())
    bad["reference_tau_s"] = -3
    path = tmp_path / "gains.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ConfigError) as err:
        read_gains_json(path)
    assert "reference_tau_s" in str(err.value) and str(path) in str(err.value) and "\n" not in str(err.value)


def test_the_tclab_program_is_a_valid_program():
    """TCLab temperatures and holds of minutes pass the program validation; the host trip is the TCLab's."""
    program = load_program(PROGRAM)
    assert [(s.temperature_c, s.hold_s) for s in program.flatten()] == [
        (30.0, 600.0),
        (50.0, 600.0),
        (40.0, 600.0),
    ]
    assert program.safety.max_temperature_c == 70.0


def test_compare_draws_the_programs_spec_not_the_chips(tmp_path: Path) -> None:
    """compare.png's error panel: the TCLab program's +-0.5 C / 1 C, the chip's 0.1 C / 0.8 C otherwise."""
    from thermo_casadi.cli.compare_cmd import SPEC_LINES, program_spec
    from thermo_casadi.pcr.program import program_to_dict

    lab, chip = tmp_path / "lab", tmp_path / "chip"
    for folder, program in ((lab, PROGRAM), (chip, REPO / "configs" / "pcr" / "paper_fig10.yaml")):
        folder.mkdir()
        (folder / "run.yaml").write_text(json.dumps({"program": program_to_dict(load_program(program))}))
    spec = program_spec(lab)
    assert {arg: spec[key] for arg, key in SPEC_LINES} == {"overshoot_c": 1.0, "hold_c": 0.5}
    assert program_spec(chip) == {} and program_spec(tmp_path / "nowhere") == {}

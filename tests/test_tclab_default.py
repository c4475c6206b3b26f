"""The default controller on a TCLab: the board's shipped gains, not the chip's paper tuning."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml
from tclab_helpers import cli

from thermo_casadi.cli.gui_cmd import start_gains
from thermo_casadi.gui.live import LiveRun
from thermo_casadi.packaged import config_root
from thermo_casadi.session import Session

PROGRAM = "tclab_30_50_40"
SHIPPED_GAINS = config_root() / "tune" / "tclab_gains.json"


def _after_settling(log: Path, transitions: list[dict]) -> list[list[float]]:
    """Each step's T1 error from when it settled (the metrics' settle_s) to its end, from the log."""
    rows = [r for r in csv.DictReader(log.open()) if not r["record"]]
    out = []
    for tr in transitions:
        t0, t1 = tr["t_start_s"] + tr["settle_s"], tr["t_start_s"] + tr["duration_s"]
        out.append([float(r["temperature_c"]) - tr["to_c"] for r in rows if t0 <= float(r["t_s"]) < t1])
    return out


@pytest.mark.parametrize("controller", [None, "default"])
def test_the_shipped_program_with_the_default_holds_the_spec(tmp_path: Path, controller: str | None) -> None:
    """run tclab_30_50_40 on the emulator: each set point within +-0.5 C after settling, overshoot <= 1 C."""
    out = tmp_path / "run"
    extra = () if controller is None else ("--controller", controller)
    r = cli("run", PROGRAM, "--device", "tclabsim://?boot_s=0.2", "--no-plots", "--out", str(out), *extra)
    assert r.returncode == 0, r.stdout + r.stderr
    run = yaml.safe_load((out / "run.yaml").read_text())
    assert run["controller"]["gains_file"] == str(SHIPPED_GAINS)
    assert run["controller"]["gains"]["kc"] == pytest.approx(json.loads(SHIPPED_GAINS.read_text())["kc"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    assert metrics["run"]["worst_overshoot_c"] <= 1.0
    transitions = metrics["transitions"]
    assert [tr["to_c"] for tr in transitions] == [30.0, 50.0, 40.0]
    assert all(tr["settle_s"] is not None and tr["overshoot_c"] <= 1.0 for tr in transitions)
    for errors in _after_settling(out / "log.csv", transitions):
        assert len(errors) > 400  # settled well inside the 10 min hold
        assert max(abs(e) for e in errors) <= 0.5


def test_a_daq_board_keeps_the_paper_tuned_default() -> None:
    """The simulated chip has no shipped default: --controller default is the preset tuned on the model."""
    with Session.open("sim") as session:
        assert session.default_controller() == "default"
        prepared = session.prepare("default")
    assert prepared.description["gains_file"] is None
    assert prepared.description["tuned"].startswith("ITSE, tau 0.2 s")


def test_a_tclab_session_prepares_its_shipped_default() -> None:
    with Session.open("tclabsim://?boot_s=0") as session:
        assert session.default_controller() == SHIPPED_GAINS
        prepared = session.prepare()
    assert prepared.description["gains_file"] == str(SHIPPED_GAINS)
    assert prepared.description["v_max_v"] == 100.0


def test_the_window_on_a_tclab_starts_from_the_shipped_default_and_the_chip_from_its_tuning() -> None:
    gains, model, options = start_gains("tclabsim://", None, None, None)
    shipped = json.loads(SHIPPED_GAINS.read_text())
    assert (gains.kc, gains.ti_s) == pytest.approx((shipped["kc"], shipped["ti_s"]))
    assert model.name == "tclab_heater1" and options["reference_tau_s"] == 30.0
    assert start_gains("sim", None, None, None) == (None, None, {})


def test_the_window_compiles_its_pi_with_the_gains_reference_filter(tmp_path: Path) -> None:
    gains, model, options = start_gains("tclabsim://?boot_s=0", None, None, None)
    live = LiveRun("tclabsim://?boot_s=0", realtime=False, model=model, gains=gains, law_options=options,
                   out_root=tmp_path, plots=False)  # fmt: skip
    try:
        live.connect()
        prepared = live._controller("default", True)
        assert prepared.controller.controller.options.reference_tau_s == 30.0
    finally:
        live.close()

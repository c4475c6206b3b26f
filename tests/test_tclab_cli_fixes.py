"""The TCLab's words outside the run: codegen's input unit, identify's initial state, tune's ``kind/name``."""

from __future__ import annotations

import json
from pathlib import Path

from tclab_helpers import REPO, cli


def test_identify_says_why_it_estimates_the_tclab_prbs_initial_state(tmp_path: Path) -> None:
    # the PRBS starts at the room's temperature, heater 1 off, but its first row is 70 %: not the steady
    # state of its first input (what auto's "steady" would assume), so auto estimates -- and says so truly
    out = tmp_path / "exp"
    r = cli("experiment", "tclab_prbs", "--device", "tclabsim://?boot_s=0", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    r = cli("identify", "--data", str(out / "tclab_prbs.csv"), "--structure", "n=2,m=1,input=v,zero=false",
            "--no-plots", "--out", str(tmp_path / "id"))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "does not start at rest" not in r.stdout
    assert (
        "initial state: auto -> estimate (tclab_prbs.csv does not start in the steady state of its first "
        "input, 70 %)" in r.stdout
    )


def test_codegen_prints_the_limit_in_the_models_input_unit(tmp_path: Path) -> None:
    config = REPO / "configs" / "codegen" / "tclab.yaml"
    r = cli("codegen", str(config), "--no-compile", "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    assert "v_max_v 100 %," in r.stdout and " V," not in r.stdout
    r = cli("codegen", "--no-compile", "--out", str(tmp_path / "b"))  # the paper's chip: volts, as ever
    assert r.returncode == 0, r.stderr
    assert "v_max_v 3.5 V," in r.stdout


def test_tune_takes_a_kind_slash_name_as_the_other_commands_do(tmp_path: Path) -> None:
    for ref in ("tune/tclab", "tclab"):
        r = cli("tune", ref, "--out", str(tmp_path / ref.replace("/", "_")))
        assert r.returncode == 0, r.stderr
        gains = json.loads((tmp_path / ref.replace("/", "_") / "gains.json").read_text())
        assert abs(gains["kc"] - 2.583) < 0.01 and gains["reference_tau_s"] == 30.0
    r = cli("tune", "tune/no_such_config", "--out", str(tmp_path / "c"))
    assert r.returncode != 0 and "tune/no_such_config: file not found" in r.stderr

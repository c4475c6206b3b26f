"""The TCLab emulator against measured records: replay, scoring, and the fidelity script's ranking."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from thermo_casadi.board.tclab_replay import load_record, replay_ours, replay_tclab_model, score
from thermo_casadi.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent
RECORDS = REPO / "tests" / "data" / "tclab"


def test_fidelity_script_ranks_our_emulator_first_on_a_measured_record():
    """Fed a real record's heater inputs, our default plant tracks T1 better than TCLabModel's equations."""
    record = RECORDS / "cbe30338book_model_data.csv"
    out = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "tclab_fidelity.py"), "--json", str(record)],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    )
    (row,) = json.loads(out.stdout)
    assert row["record"] == "cbe30338book_model_data"
    assert row["better"] == "ours"
    assert row["ours_rmse_c"] < row["tclabmodel_rmse_c"]
    assert row["ours_rmse_c"] < 1.0  # within about three ADC codes over the whole 10 min step


def test_every_stored_record_is_tracked_better_by_our_defaults():
    """The defaults beat TCLabModel on each shipped record, not only on average."""
    for path in sorted(RECORDS.glob("*.csv")):
        rec = load_record(path)
        ours, theirs = score(replay_ours(rec), rec.t1), score(replay_tclab_model(rec), rec.t1)
        assert ours.rmse_c < theirs.rmse_c, path.name
        assert rec.source  # each record says where it comes from


def test_tclab_model_replay_matches_the_tclab_package():
    """Our transcription of TCLabModel's equations integrates as the package's own class does."""
    tclab = pytest.importorskip("tclab")
    rec = load_record(RECORDS / "kantor_tclab_step50.csv")
    model = tclab.TCLabModel(synced=False)
    model.Ta = rec.ambient_c
    model._H1, model._H2, model._T1, model._T2 = rec.t1[0], rec.t2[0], rec.t1[0], rec.t2[0]
    model.tlast = 0.0
    theirs = [rec.t1[0]]
    for k in range(len(rec.time_s) - 1):
        model.Q1(rec.q1[k])
        model.Q2(rec.q2[k])
        model.update(rec.time_s[k + 1])
        theirs.append(model._T1)
    ours = replay_tclab_model(rec)
    assert max(abs(a - b) for a, b in zip(ours, theirs, strict=True)) < 0.05


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("time_s,Q1,Q2,T1\n0,0,0,20\n1,0,0,20\n", "column 'T2' missing"),
        ("time_s,Q1,Q2,T1,T2\n0,0,0,20,20\n1,abc,0,20,20\n", "row 3, column 'Q1': 'abc' is not a number"),
        ("time_s,Q1,Q2,T1,T2\n0,0,0,20,20\n1,120,0,20,20\n", "allowed: a heater % in 0..100"),
        ("time_s,Q1,Q2,T1,T2\n0,0,0,20,20\n0,0,0,20,20\n", "times must increase"),
        ("time_s,Q1,Q2,T1,T2\n0,0,0,20,20\n", "needs at least 2"),
    ],
)
def test_a_bad_record_is_one_line_naming_file_and_column(tmp_path, text, needle):
    """A malformed record fails with one line that names the file and what is wrong."""
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_record(path)
    assert needle in str(err.value) and str(path) in str(err.value) and "\n" not in str(err.value)


def test_fidelity_script_bad_record_exits_2_with_one_line(tmp_path):
    """The script reports a bad record in one line, no traceback."""
    path = tmp_path / "bad.csv"
    path.write_text("time_s,Q1\n0,0\n")
    out = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "tclab_fidelity.py"), str(path)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "missing" in out.stderr and "Traceback" not in out.stderr

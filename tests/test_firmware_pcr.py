"""A PCR run on the host-compiled firmware (--device fw) meets the Python board's metrics."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.firmware_helpers import need
from thermo_casadi.cli import main


@pytest.mark.slow
def test_paper_fig10_on_the_firmware_meets_the_simulated_boards_metrics(
    tmp_path: Path, repo: Path, capsys: pytest.CaptureFixture
) -> None:
    need("gcc")
    program = repo / "configs" / "pcr" / "paper_fig10.yaml"
    metrics = {}
    for device in ("sim", "fw"):
        out = tmp_path / device
        assert main(["run", str(program), "--device", device, "--out", str(out), "--no-plots"]) == 0
        assert "completed" in capsys.readouterr().out
        metrics[device] = json.loads((out / "metrics.json").read_text())
    sim, fw = metrics["sim"]["run"], metrics["fw"]["run"]
    # same plant, same seed; the firmware's ADC converts once per sample, the Python board draws
    # its noise per reply, so the runs differ by the 0.02 C sensor noise, not by behaviour. A hold
    # starts when the chip enters the hold-start band, so that noise can move a hold by a sample
    # or two (1,381 against 1,382 samples was seen) without any difference in behaviour.
    noise = 0.02
    assert fw["transitions"] == sim["transitions"]
    assert abs(fw["samples"] - sim["samples"]) <= fw["transitions"]
    assert fw["worst_overshoot_c"] == pytest.approx(sim["worst_overshoot_c"], abs=4 * noise)
    assert fw["worst_error_after_s_c"] == pytest.approx(sim["worst_error_after_s_c"], abs=4 * noise)
    assert fw["mean_heating_c_per_s"] == pytest.approx(sim["mean_heating_c_per_s"], rel=0.02)
    assert fw["mean_cooling_c_per_s"] == pytest.approx(sim["mean_cooling_c_per_s"], rel=0.02)
    assert fw["worst_overshoot_c"] <= 0.8 and fw["worst_error_after_s_c"] <= 0.1  # the run test's bar
    for a, b in zip(metrics["sim"]["transitions"], metrics["fw"]["transitions"], strict=True):
        assert a["to_c"] == b["to_c"] and b["from_c"] == pytest.approx(a["from_c"], abs=4 * noise)
        if a["settle_s"] is not None:
            assert b["settle_s"] == pytest.approx(a["settle_s"], abs=0.2)

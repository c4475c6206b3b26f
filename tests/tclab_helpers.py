"""What the TCLab workflow tests share: the emulator's URL, the CLI, the shipped model and its gains."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.parse
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: The shipped TCLab default controller (``configs/tune/tclab_gains.json``: ITSE-tuned on the model
#: identified from the default emulator) and its model, as a test writes them into its own folder.
GAINS = json.loads((REPO / "configs" / "tune" / "tclab_gains.json").read_text())
MODEL = {k: v for k, v in GAINS["model"].items() if k != "path"}  # the path is relative to configs/tune
GAINS["model"] = MODEL


def lab(tmp_path: Path, faults: str = "") -> str:
    """A ``tclabsim://`` URL on a plant file in ``tmp_path`` (lock-step, a short boot)."""
    plant = tmp_path / "lab.yaml"
    plant.write_text("kind: tclab\n" + (f"faults: {faults}\n" if faults else ""))
    return "tclabsim://?" + urllib.parse.urlencode({"boot_s": "0.2", "plant": str(plant)})


def cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess[str]:
    """``thermo-casadi ARGS`` in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "thermo_casadi", *args], capture_output=True, text=True, timeout=300, env=env
    )

"""What the TCLab workflow tests share: the emulator's URL, the CLI, a small model and its gains."""

from __future__ import annotations

import subprocess
import sys
import urllib.parse
from pathlib import Path

#: A first-order TCLab (T1 per % of heater 1: 0.44 C, tau 130 s) and PI gains ITSE-tuned on it
#: (``thermo-casadi tune --model it --tau 60 --horizon 600``): the tests' own, s4-24b ships the real ones.
MODEL = {
    "name": "tclab_first_order",
    "structure": {"n": 1, "m": 1, "input": "v", "zero": False},
    "params": {"a1": 0.0077, "b1": 0.0034},
    "ambient_c": 23.0,
    "dt_s": 1.0,
}
GAINS = {"kc": 2.39, "ti_s": 73.9, "dt_s": 1.0, "model": MODEL}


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

"""The whole workflow on the TCLab emulator, the way it runs on a real TCLab.

experiment -> identify -> tune -> codegen -> run -> compare -> summary, each
step the ``thermo-casadi`` command the README shows (its own process, on the
lock-step emulator ``tclabsim://``), its printed lines kept in the step's
folder as ``output.txt``:

1. the shipped ``tclab_step`` and ``tclab_prbs`` experiments (heater 1 in %);
2. ``identify`` on the PRBS, validated on the step (linear, ``n=2``, input heater %);
3. ``tune`` with the shipped TCLab tune config on the identified model;
4. ``codegen`` of the default preset with those gains, heater 0..100 %;
5. ``run`` of the shipped program ``tclab_30_50_40`` with the generated controller;
6. the same program with the board's shipped default controller, and ``compare``.

The summary checks every step of both runs against the program's ``spec:``
(overshoot, largest error in the hold after settling). Like the chip's demo
(:mod:`thermo_casadi.demo`) the pipeline learns the plant from its own
experiments; the emulator's parameters are never read.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import urllib.parse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ThermoCasadiError
from .model import load_model
from .packaged import find_config
from .pcr.program import load_program
from .safepath import inside, write_atomic
from .serialize import write_json

#: The shipped configs the TCLab demo runs, by role (``thermo-casadi configs list``).
TCLAB_DEMO_CONFIGS: dict[str, str] = {
    "step": "experiments/tclab_step",
    "prbs": "experiments/tclab_prbs",
    "tune": "tune/tclab",
    "program": "pcr/tclab_30_50_40",
}
#: The structure identified: T1 from heater 1 %, second order (heater and sensor lag), no zero.
STRUCTURE = "n=2,m=1,input=v,zero=false,name=tclab_n2"
#: The spec a TCLab program is held to unless its ``spec:`` says: +-0.5 C (about 1.5 ADC codes), 1 C.
ISSUE_SPEC: dict[str, float] = {"max_overshoot_c": 1.0, "max_hold_error_c": 0.5}
#: The status the run line of a finished run starts with (``completed: 2206 samples ...``).
RUN_STATUS = "completed"
#: The emulator, lock-step, with a short boot (the real sketch ignores input for about 1 s after reset).
DEVICE = "tclabsim://?boot_s=0.2"


@dataclass(frozen=True)
class TCLabDemoResult:
    """Where everything went, and the summary printed at the end."""

    out_dir: Path
    summary: dict[str, Any]
    text: str


def device_url(plant: str | Path | None) -> str:
    """The emulator's URL, on ``plant`` (a ``kind: tclab`` plant YAML) if given."""
    if plant is None:
        return DEVICE
    return DEVICE + "&" + urllib.parse.urlencode({"plant": str(Path(plant).resolve())})


#: Runs ``thermo-casadi ARGS``; returns its exit status and what it printed (stdout, then stderr).
Command = Callable[[list[str]], tuple[int, str]]


def thermo_casadi_process(args: list[str]) -> tuple[int, str]:
    """``thermo-casadi ARGS`` as its own process (this Python, ``-m thermo_casadi``), as a user types it.

    Parameters
    ----------
    args
        The command line after ``thermo-casadi``.

    Returns
    -------
    tuple
        Exit status, and stdout followed by stderr.
    """
    done = subprocess.run([sys.executable, "-m", "thermo_casadi", *args], capture_output=True, text=True)
    return done.returncode, done.stdout + done.stderr


def _command(main: Command, args: Sequence[str], log: Path, starts: str = "") -> str:
    """Run ``thermo-casadi ARGS`` here, its output into ``log``; its last line (starting ``starts``).

    Raises
    ------
    ThermoCasadiError
        The command failed: its last printed line, and where the rest is.
    """
    code, text = main(list(args))
    write_atomic(log, f"$ thermo-casadi {' '.join(args)}\n{text}")
    lines = [x for x in text.splitlines() if x.strip()]
    last = lines[-1] if lines else ""
    if code != 0:
        raise ThermoCasadiError(
            f"demo --board tclab: thermo-casadi {args[0]} exited {code}: {last} (see {log})"
        )
    return next((x for x in reversed(lines) if x.startswith(starts)), last)


def run_tclab_demo(
    out_dir: str | Path = "out/demo_tclab",
    plant: str | Path | None = None,
    *,
    command: Command = thermo_casadi_process,
    plots: bool = True,
    say: Callable[[str], None] = print,
) -> TCLabDemoResult:
    """Run the TCLab workflow on the lock-step emulator and write every step's artefacts.

    Parameters
    ----------
    out_dir
        Output folder: ``01_experiment`` .. ``06_compare``, ``summary.json``, ``summary.txt``.
    plant
        A ``kind: tclab`` plant YAML for the emulator (default: its default plant).
    command
        What runs a ``thermo-casadi`` command line (default: its own process, as a user types it).
    plots
        Draw the PNGs; ``False`` writes every other artefact.
    say
        Where progress lines go.

    Returns
    -------
    TCLabDemoResult

    Raises
    ------
    ThermoCasadiError
        A step failed (its one line, and the file with its output).
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    device = device_url(plant)
    no_plots = () if plots else ("--no-plots",)
    path = {role: find_config(name).path for role, name in TCLAB_DEMO_CONFIGS.items()}
    exp, ident, tune, code = (
        inside(out, d) for d in ("01_experiment", "02_identify", "03_tune", "04_codegen")
    )
    generated, default = inside(out, "05_run"), inside(out, "06_compare", "default")

    say(f"[1/6] experiments on the TCLab emulator ({device}): tclab_step, tclab_prbs")
    for role in ("step", "prbs"):
        line = _command(
            command,
            ["experiment", str(path[role]), "--device", device, "--out", str(exp), "--quiet"],
            inside(exp, f"{role}_output.txt"),
        )
        say(f"      {line}")

    say(f"[2/6] identify: {STRUCTURE} (input heater1 %), PRBS for estimation, the step for validation")
    _command(
        command,
        ["identify", "--data", str(exp / "tclab_prbs.csv"), "--validation", str(exp / "tclab_step.csv"),
         "--structure", STRUCTURE, "--out", str(ident), *no_plots],
        inside(ident, "output.txt"),
    )  # fmt: skip
    model_path = ident / "models" / "tclab_n2.yaml"
    model = load_model(model_path)
    constants = sorted(-1.0 / p.real for p in model.poles())
    taus = ", ".join(f"{c:.1f}" for c in constants)
    say(f"      DC gain {model.dc_gain():.4f} C/%, time constants {taus} s")

    say(f"[3/6] tune: {path['tune'].name} on the identified model")
    _command(
        command,
        ["tune", str(path["tune"]), "--model", str(model_path), "--out", str(tune)],
        inside(tune, "output.txt"),
    )
    gains = json.loads((tune / "gains.json").read_text(encoding="utf-8"))
    say(f"      kc {gains['kc']:.4f} %/C, ti {gains['ti_s']:.2f} s")

    say("[4/6] codegen: the default preset with those gains, heater 1 0..100 %, compiled")
    _command(
        command,
        ["codegen", "--gains", str(tune / "gains.json"), "--v-max", "100", "--name", "thermo_tclab",
         "--out", str(code)],
        inside(code, "output.txt"),
    )  # fmt: skip

    program = load_program(path["program"])
    say(f"[5/6] run {program.name} with the generated controller")
    line = _command(
        command,
        ["run", str(path["program"]), "--device", device, "--controller", str(code),
         "--out", str(generated), "--force", *no_plots],
        inside(out, "05_output.txt"),
        f"{RUN_STATUS}: ",
    )  # fmt: skip
    say(f"      {line}")

    say("[6/6] the same program with the board's shipped default controller, and compare")
    _command(
        command,
        ["run", str(path["program"]), "--device", device, "--out", str(default), "--force", *no_plots],
        inside(out, "06_compare", "default_output.txt"),
    )  # fmt: skip
    _command(
        command,
        ["compare", str(generated), str(default), "--names", "generated", "shipped default",
         "--out", str(inside(out, "06_compare")), "--title", f"{program.name}: generated vs shipped default"],
        inside(out, "06_compare", "output.txt"),
    )  # fmt: skip

    spec = {**ISSUE_SPEC, **dict(program.spec)}  # the program's own spec: wins
    summary = {
        "device": device,
        "configs": {role: str(p) for role, p in path.items()},
        "identified": {
            "model": str(model_path),
            "structure": model.structure.to_dict(),
            "params": dict(model.params),
            "ambient_c": model.ambient_c,
            "dc_gain_c_per_pct": model.dc_gain(),
            "time_constants_s": constants,
        },
        "gains": {k: gains.get(k) for k in ("kc", "ti_s", "ki", "tau_s", "reference_tau_s")},
        "spec": spec,
        "runs": {"generated": run_verdict(generated, spec), "shipped_default": run_verdict(default, spec)},
        "wall_s": time.perf_counter() - t_start,
    }
    summary["files"] = sorted({*written(out), "summary.json", "summary.txt"})  # the two written next
    write_json(inside(out, "summary.json"), summary)
    text = format_tclab_summary(summary)
    write_atomic(inside(out, "summary.txt"), text + "\n")
    say(text)
    return TCLabDemoResult(out, summary, text)


def run_verdict(folder: Path, spec: dict[str, float]) -> dict[str, Any]:
    """A run's status and, step by step, its overshoot and largest hold error against ``spec``.

    Parameters
    ----------
    folder
        A run folder (its ``metrics.json``).
    spec
        ``max_overshoot_c`` and ``max_hold_error_c``.

    Returns
    -------
    dict
        ``status``, ``steps`` (``to_c``, ``settle_s``, ``overshoot_c``, ``hold_error_c``, ``ok``),
        ``in_spec``, ``folder``.
    """
    metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    steps = []
    for tr in metrics["transitions"]:
        hold = tr["hold"]["max_abs_error_c"]  # the hold starts when T1 is first inside the band
        ok = (
            tr["settle_s"] is not None
            and tr["overshoot_c"] <= spec["max_overshoot_c"]
            and hold is not None
            and hold <= spec["max_hold_error_c"]
        )
        steps.append(
            {"from_c": tr["from_c"], "to_c": tr["to_c"], "settle_s": tr["settle_s"],
             "overshoot_c": tr["overshoot_c"], "hold_error_c": hold, "ok": ok}
        )  # fmt: skip
    status = metrics["status"]
    return {
        "status": status,
        "folder": str(folder),
        "steps": steps,
        "in_spec": status == "completed" and bool(steps) and all(s["ok"] for s in steps),
    }


def written(out: Path) -> list[str]:
    """Every file under ``out`` (a run moved aside by an earlier demo included), relative to it, sorted."""
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())


def format_tclab_summary(summary: dict[str, Any]) -> str:
    """The human-readable summary printed at the end of ``demo --board tclab``."""
    ident, g, spec = summary["identified"], summary["gains"], summary["spec"]
    lines = ["", "== thermo_casadi demo --board tclab: summary =="]
    lines.append(
        f"identified: DC gain {ident['dc_gain_c_per_pct']:.4f} C/%, time constants "
        + ", ".join(f"{c:.1f}" for c in ident["time_constants_s"])
        + f" s, ambient {ident['ambient_c']:.2f} C ({ident['model']})"
    )
    ref = "" if g.get("reference_tau_s") is None else f", reference filter {g['reference_tau_s']:g} s"
    lines.append(f"ITSE gains: kc {g['kc']:.4f} %/C, ti {g['ti_s']:.2f} s (tau {g['tau_s']:g} s{ref})")
    lines.append(
        f"spec: overshoot <= {spec['max_overshoot_c']:g} C, hold error <= +-{spec['max_hold_error_c']:g} C "
        "after settling"
    )
    for name, run in summary["runs"].items():
        verdict = "IN SPEC" if run["in_spec"] else "OUT OF SPEC"
        lines.append(f"{name}: {run['status']}, {verdict}")
        for s in run["steps"]:
            settle = "-" if s["settle_s"] is None else f"{s['settle_s']:.0f} s"
            hold = "-" if s["hold_error_c"] is None else f"{s['hold_error_c']:.2f} C"
            lines.append(
                f"  {s['from_c']:5.1f} -> {s['to_c']:4.1f} C: settled after {settle}, overshoot "
                f"{s['overshoot_c']:.2f} C, hold error {hold}  {'ok' if s['ok'] else 'FAIL'}"
            )
    lines.append(f"files: {len(summary['files'])} in the folder; wall time {summary['wall_s']:.1f} s")
    return "\n".join(lines)

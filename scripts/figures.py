"""Refresh every figure quoted in README.md and docs/ from one run on this machine.

Every number in README.md and docs/*.md that comes from running something
(a timing, a ratio, an ISE, a settling time, an overshoot, a count) sits
between markers, and one *section* of this script produces it:

* inline: ``<!-- figure:KEY -->...<!-- /figure -->``;
* blocks: ``<!-- figures:NAME -->...<!-- /figures:NAME -->`` (a table, or a
  command's output verbatim), opened by a line naming the command, the
  machine and whether the numbers are seeded (the same on any machine) or
  timings (this machine, at this load).

A section runs its commands (the demo, ``thermo-casadi run / identify /
tune / limits / experiment / model step / codegen / robustness / firmware
build``, the ``scripts/*.py`` that print figures -- ``control_figures``,
``mpc_targets``, ``network_targets``, ``board_numbers``, ``firmware_cycles``,
``s51_uart_speed``, ``real_record_example`` -- and every
``scripts/bench_*.py``), keeps
what they printed or wrote in ``docs/img/figures.json`` (with the machine:
host, CPU, cores, OS, versions, commit, load average at start and end),
copies its images into ``docs/img/``, and the markers of every page are then
rewritten from ``figures.json``. ``tests/test_figures.py`` checks that every
marker has exactly one producer here and the other way round, and that the
pages agree with ``figures.json``.

    python scripts/figures.py [--note "shared by 4 developers"]   # everything, ~20 min on 2 cores
    python scripts/figures.py --only bench_board --only bench_pcr   # some sections; the others keep theirs
    python scripts/figures.py --skip gui                            # all but some
    python scripts/figures.py --rewrite-only                        # only the pages, from figures.json
    python scripts/figures.py --list                                # the sections and their markers

Look at the PNGs afterwards.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
IMG = REPO / "docs" / "img"
STORE = IMG / "figures.json"
PY = sys.executable

#: Inline and block markers; a block's end names its block.
INLINE = re.compile(r"<!-- figure:([A-Za-z0-9_.-]+) -->(.*?)<!-- /figure -->", re.S)
BLOCK = re.compile(r"<!-- figures:([A-Za-z0-9_.-]+) -->(.*?)<!-- /figures:\1 -->", re.S)

#: Kinds of section: ``seeded`` numbers are the same on any machine (seeded
#: simulations and fits); ``timing`` numbers are this machine's at this load;
#: ``mixed`` sections print both (the block says which are which).
KINDS = ("seeded", "timing", "mixed")


def doc_files() -> list[Path]:
    """README.md and every page of docs/."""
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def markers_in(text: str) -> list[str]:
    """The markers of a page, as ``figure:KEY`` / ``figures:NAME``, in order."""
    found = [f"figure:{m.group(1)}" for m in INLINE.finditer(text)]
    found += [f"figures:{m.group(1)}" for m in BLOCK.finditer(text)]
    return found


def rewrite_text(text: str, values: dict[str, str]) -> str:
    """Replace the content of every marker that ``values`` has; the others are kept."""

    def inline(m: re.Match) -> str:
        key = f"figure:{m.group(1)}"
        if key not in values:
            return m.group(0)
        return f"<!-- {key} -->{values[key]}<!-- /figure -->"

    def block(m: re.Match) -> str:
        key = f"figures:{m.group(1)}"
        if key not in values:
            return m.group(0)
        return f"<!-- {key} -->\n{values[key].strip(chr(10))}\n<!-- /{key} -->"

    return BLOCK.sub(block, INLINE.sub(inline, text))


# --------------------------------------------------------------------------- the machine and commands


def machine(note: str) -> dict:
    """What this run ran on (also the load, since the machine may be shared)."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True)
    import casadi
    import numpy

    return {
        "host": platform.node(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "numpy": numpy.__version__,
        "commit": commit.stdout.strip() or "unknown",
        "note": note,
    }


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


@dataclass
class Run:
    """One section's run: its scratch folder and the commands it ran (shown in its blocks)."""

    tmp: Path
    commands: list[str] = field(default_factory=list)
    last_stderr: str = ""

    def cmd(
        self,
        argv: list[str],
        timeout: float = 1800,
        check: bool = True,
        cwd: Path = REPO,
        env: dict | None = None,
    ) -> tuple:
        """Run a command: wall seconds, stdout, exit status.

        This checkout's package comes first on ``PYTHONPATH`` (also from another
        folder). With ``check`` a failure raises with the end of stderr; benchmarks
        exit 1 when a floor is missed, which is a figure to report, not a failure.
        """
        path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
        env = {**os.environ, "PYTHONPATH": path, **(env or {})}
        shown = [a.replace(str(self.tmp), "OUT").replace(str(REPO) + "/", "") for a in argv]
        shown[0] = "python" if argv[0] == PY else shown[0]
        self.commands.append(" ".join(_collapse_numbers(shown)))
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
        wall = time.perf_counter() - t0
        self.last_stderr = proc.stderr
        if check and proc.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} exited {proc.returncode}:\n{proc.stderr[-3000:]}")
        return wall, proc.stdout, proc.returncode

    def tc(self, *args: str, **kw: Any) -> tuple:
        """``thermo-casadi ARGS`` (this checkout's, through ``python -m``)."""
        return self.cmd([PY, "-m", "thermo_casadi", *args], **kw)

    def script(self, name: str, *args: str, **kw: Any) -> tuple:
        """``python scripts/NAME.py ARGS``."""
        return self.cmd([PY, str(REPO / "scripts" / f"{name}.py"), *args], **kw)


def _collapse_numbers(args: list[str], longest: int = 6) -> list[str]:
    """A long run of numbers (a sweep) shown as ``first second ... last (N values)``."""

    def number(a: str) -> bool:
        try:
            float(a)
        except ValueError:
            return False
        return True

    out: list[str] = []
    i = 0
    while i < len(args):
        j = i
        while j < len(args) and number(args[j]):
            j += 1
        if j - i > longest:
            out += [args[i], args[i + 1], "...", args[j - 1], f"({j - i} values)"]
            i = j
        else:
            out.append(args[i])
            i += 1
    return out


def copy_image(src: Path, name: str) -> None:
    """Copy an image a command wrote into docs/img/ (it must exist)."""
    if not src.exists():
        raise RuntimeError(f"{src} was not written")
    shutil.copy(src, IMG / name)


def grab(pattern: str, text: str, what: str) -> re.Match:
    """A regex match that must be there (a script's output changed: say which figure)."""
    m = re.search(pattern, text, re.M)
    if m is None:
        raise RuntimeError(f"{what}: {pattern!r} not found in the output")
    return m


def verbatim(text: str) -> str:
    return "```text\n" + text.strip("\n") + "\n```"


def where(rec: dict, short: bool = False) -> str:
    """The machine and its load, for a timing."""
    m = rec["machine"]
    note = f", {m['note']}" if m.get("note") else ""
    load = rec.get("load", [0.0, 0.0])
    if short:
        return f"{m['cores']}-core {m['host']}{note}, load {load[0]:.0f}-{load[1]:.0f}"
    return (
        f"{m['host']} ({m['cpu']}, {m['cores']} cores{note}), load average {load[0]:.1f} at the start "
        f"and {load[1]:.1f} at the end"
    )


def machine_label(rec: dict) -> str:
    """The machine of a README timing, named so that a reader on another one does not take it as a promise."""
    m = rec["machine"]
    cpu = " ".join(str(m.get("cpu", "")).split()[:2])  # "AMD EPYC", "Intel(R) Xeon(R)"
    note = f", {m['note']}" if m.get("note") else ""
    load = rec.get("load", [0.0, 0.0])
    return f"{m['cores']}-core {cpu} VM{note}, load {load[0]:.0f}-{load[1]:.0f}; scales with the machine"


def provenance(name: str, rec: dict) -> str:
    """The line that opens every block: the command, the machine, what kind of numbers."""
    cmds = "; ".join(f"`{c}`" for c in rec["commands"]) or "(no command)"
    m = rec["machine"]
    head = (
        f"<sub>Generated by `python scripts/figures.py --only {name}` at {rec['at']} "
        f"(commit {m['commit']}): {cmds}."
    )
    note = SECTIONS[name].note if name in SECTIONS else ""
    if note:
        tail = f" {note}"
    elif rec["kind"] == "seeded":
        tail = " Seeded: these numbers are the same on any machine."
    elif rec["kind"] == "timing":
        tail = f" Timings on {where(rec)}: they move with the machine and its load."
    else:
        tail = (
            f" Results are seeded (the same on any machine); times (s, ms, µs, per second) are from "
            f"{where(rec)}."
        )
    return head + tail + "</sub>"


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class Section:
    """A producer of figures: runs its commands, keeps data, renders the markers it owns."""

    name: str
    kind: str
    run: Callable[[Run], dict]
    render: Callable[[dict, dict], dict[str, str]]
    produces: tuple[str, ...]
    images: tuple[str, ...] = ()
    note: str = ""


SECTIONS: dict[str, Section] = {}


def section(name: str, kind: str, produces: tuple[str, ...], images: tuple[str, ...] = (), note: str = ""):
    """Register a section: decorate its run function; ``render_NAME`` renders it.

    ``note`` replaces the provenance line's general statement of the kind.
    """
    assert kind in KINDS, kind

    def deco(run: Callable[[Run], dict]) -> Callable[[Run], dict]:
        render = globals()[f"render_{name}"]
        SECTIONS[name] = Section(name, kind, run, render, produces, images, note)
        return run

    return deco


def render_all(store: dict) -> dict[str, str]:
    """Every marker's text from the stored records (sections never run are left out)."""
    values: dict[str, str] = {}
    for name, sec in SECTIONS.items():
        rec = store.get("sections", {}).get(name)
        if rec is None:
            continue
        out = sec.render(rec["data"], rec)
        if set(out) != set(sec.produces):
            raise RuntimeError(f"section {name} rendered {sorted(out)}, declared {sorted(sec.produces)}")
        for key, text in out.items():
            values[key] = f"{provenance(name, rec)}\n\n{text}" if key.startswith("figures:") else text
    return values


# ---- model step (reproduction.md, Fig. 4)


def render_model_step(d: dict, rec: dict) -> dict[str, str]:
    s = d["step"]
    slow, fast = sorted(d["modes"], key=lambda mode: -mode["pole_per_s"])
    return {
        "figure:fig4_step": (
            f"From the steady state at {s['initial_c']:.1f} °C the temperature rises by "
            f"{s['after_1s_c'] - s['initial_c']:.1f} °C within a second "
            f"({s['share_reached_after_1s'] * 100:.0f} % of the way to {s['steady_final_c']:.1f} °C) — the "
            f"fast mode (pole {fast['pole_per_s']:.3f} 1/s, τ = {-1 / fast['pole_per_s']:.2f} s, "
            f"{fast['dc_share_c_per_q']:.2f} °C per V² of q) — and then creeps with the slow mode (pole "
            f"{slow['pole_per_s']:.3f} 1/s, τ = {-1 / slow['pole_per_s']:.1f} s, "
            f"{slow['dc_share_c_per_q']:.2f} °C per V²)"
        )
    }


@section("model_step", "seeded", ("figure:fig4_step",), ("model4_step.png",))
def run_model_step(r: Run) -> dict:
    out = r.tmp / "step"
    r.tc(
        "model",
        "step",
        "configs/models/paper_table1_model4.yaml",
        "--volts",
        "2.25",
        "3.0",
        "--out",
        str(out),
    )
    copy_image(out / "step.png", "model4_step.png")
    _, show, _ = r.tc("model", "show", "configs/models/paper_table1_model4.yaml", "--json")
    return {"step": json.loads((out / "step.json").read_text()), "modes": json.loads(show)["modes"]}


# ---- ITSE tuning (control.md)

#: The horizons of the table in control.md (the plot has every 0.01 s).
HORIZON_ROWS_S = (1.0, 1.2, 1.21, 1.25, 1.26, 1.27, 1.32, 1.5, 2.0, 2.2)


def render_tune(d: dict, rec: dict) -> dict[str, str]:
    g = d["gains"]
    paper_kc, paper_ti = 0.2107, 0.2242
    return {
        "figure:itse_gains": (
            f"**kc = {g['kc']:.4f} ({(g['kc'] / paper_kc - 1) * 100:+.1f} %), ti = {g['ti_s']:.4f} s "
            f"({(g['ti_s'] / paper_ti - 1) * 100:+.1f} %)**, ITSE {g['itse']:.4g}"
        ),
        "figures:itse_tune": verbatim(d["output"]),
        "figures:itse_horizon": "| horizon (s) | samples | kc | ti (s) | ITSE |\n|---|---|---|---|---|\n"
        + "\n".join(
            f"| {p['horizon_s']:.2f} | {int(p['horizon_s'] / g['dt_s'] + 1e-9)} | {p['kc']:.4f} | "
            f"{p['ti_s']:.4f} | {p['itse']:.4g} |"
            for p in d["horizon"]
            if round(p["horizon_s"], 2) in HORIZON_ROWS_S
        ),
    }


@section(
    "tune",
    "mixed",
    ("figure:itse_gains", "figures:itse_tune", "figures:itse_horizon"),
    ("itse_gains.png", "itse_tradeoff.png", "itse_horizon.png"),
)
def run_tune(r: Run) -> dict:
    out = r.tmp / "tune"
    horizons = [f"{0.8 + 0.01 * i:.2f}" for i in range(141)]  # 0.80 .. 2.20 s: the plot
    _, text, _ = r.tc(
        "tune", "configs/tune/paper_model4.yaml", "--sweep-horizon", *horizons, "--out", str(out)
    )
    for png, name in (("gains", "itse_gains"), ("tradeoff", "itse_tradeoff"), ("horizon", "itse_horizon")):
        copy_image(out / f"{png}.png", f"{name}.png")
    horizon = json.loads((out / "horizon.json").read_text())
    text = "\n".join(line for line in text.splitlines() if not line.startswith("wrote "))
    return {
        "gains": json.loads((out / "gains.json").read_text()),
        "horizon": horizon.get("points", horizon),
        "output": text,
    }


# ---- minimum-time limits (optimal.md)


def render_limits(d: dict, rec: dict) -> dict[str, str]:
    rows = [
        "| transition | [reference.md](reference.md) | grid, band | continuous, band | "
        "grid, exact steady state | continuous, exact |"
    ]
    rows.append("|---|---|---|---|---|---|")
    for t in d["band01"]["transitions"]:
        ref = REFERENCE_MIN_TIMES_S.get((t["from_c"], t["to_c"]))
        exact_ref = " (reference: 6.5 s)" if (t["from_c"], t["to_c"]) == (55.0, 95.0) else ""
        rows.append(
            f"| {t['from_c']:.0f} -> {t['to_c']:.0f} | {ref:.2f} s | **{t['min_time_band_s']:.3f} s** | "
            f"{t['continuous_band_s']:.3f} s | {t['min_time_exact_s']:.3f} s{exact_ref} | "
            f"{t['continuous_exact_s']:.3f} s |"
        )
    band05 = ", ".join(f"{t['min_time_band_s']:.3f}" for t in d["band05"]["transitions"])
    return {
        "figures:limits_pcr": "\n".join(rows),
        "figure:limits_band05": f"{band05} s",
        "figure:limits_band05_9555": next(
            f"{t['min_time_band_s']:.3f} s"
            for t in d["band05"]["transitions"]
            if (t["from_c"], t["to_c"]) == (95.0, 55.0)
        ),
        "figure:limits_wall": f"{d['wall_s']:.0f} s for all 24 problems on {where(rec, short=True)}",
    }


#: The paper's minimum times (docs/reference.md), for the comparison column.
REFERENCE_MIN_TIMES_S = {
    (55.0, 95.0): 1.05,
    (95.0, 55.0): 2.15,
    (55.0, 72.0): 0.22,
    (72.0, 95.0): 0.50,
    (95.0, 72.0): 0.44,
    (72.0, 55.0): 0.55,
}


@section(
    "limits",
    "mixed",
    ("figures:limits_pcr", "figure:limits_band05", "figure:limits_band05_9555", "figure:limits_wall"),
    ("limits_pcr.png",),
)
def run_limits(r: Run) -> dict:
    wall, _, _ = r.tc("limits", "--pcr", "--band", "0.1", "--out", str(r.tmp / "b01"))
    copy_image(r.tmp / "b01" / "limits.png", "limits_pcr.png")
    r.tc("limits", "--pcr", "--band", "0.5", "--no-continuous", "--out", str(r.tmp / "b05"))

    def load(sub: str) -> dict:
        data = json.loads((r.tmp / sub / "limits.json").read_text())
        keep = (
            "from_c",
            "to_c",
            "min_time_band_s",
            "min_time_exact_s",
            "continuous_band_s",
            "continuous_exact_s",
        )
        return {"transitions": [{k: t.get(k) for k in keep} for t in data["transitions"]]}

    return {"band01": load("b01"), "band05": load("b05"), "wall_s": wall}


# ---- identification (identification.md)

#: The paper's Table 1 ISEs, for the comparison column.
PAPER_TABLE1_ISE = {
    "m1": "1232.4",
    "m2": "1464.5",
    "m3": "122.7",
    "m4": "18.43",
    "m5": "17.84",
    "n3": '"almost the same"',
}


def _structure_label(s: dict) -> str:
    u = "v²" if s["input"] == "v2" else s["input"]
    zero = "" if s.get("zero", True) else ", no zero"
    return f"n={s['n']}, u={u}, m={s['m']}{zero}"


def _identify_table(models: list[dict], selected: str, paper: dict | None) -> str:
    names = ("a1", "a2", "a3", "b1", "b2", "b3", "p1", "p2")
    used = [n for n in names if any(n in m["params"] for m in models)]
    head = ["model", "structure", *used, "ISE (est.)", "ISE (val.)", "status"] + (
        ["paper ISE"] if paper else []
    )
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in models:
        vague = set(m.get("std_not_meaningful") or [])
        cells = [f"{m['params'][n]:.4g}{'?' if n in vague else ''}" if n in m["params"] else "" for n in used]
        est, val = m["ise"], m["validation"][0]["ise_c2s"] if m.get("validation") else float("nan")
        name = f"**{m['name']}**" if m["name"] == selected else m["name"]
        ise = [f"**{est:.2f}**", f"**{val:.2f}**"] if m["name"] == selected else [f"{est:.2f}", f"{val:.2f}"]
        row = [name, _structure_label(m["structure"]), *cells, *ise, m.get("status", "")]
        rows.append("| " + " | ".join(row + ([paper.get(m["name"], "")] if paper else [])) + " |")
    return "\n".join(rows) + "\n\n(`?`: a standard error the data leave meaningless, see Identifiability.)"


def _identify_keep(result: dict) -> dict:
    keep = (
        "name",
        "structure",
        "params",
        "std",
        "ise",
        "validation",
        "status",
        "std_not_meaningful",
        "solver",
        "wall_s",
    )
    models = []
    for m in result["models"]:
        k = {key: m.get(key) for key in keep}
        k["validation"] = [{"ise_c2s": v["ise_c2s"]} for v in m.get("validation") or []]
        k["solver"] = {key: m["solver"].get(key) for key in ("termination", "iterations")}
        models.append(k)
    return {"models": models, "selected": result["selected"], "total_wall_s": result["total_wall_s"]}


def render_identify_table1(d: dict, rec: dict) -> dict[str, str]:
    by = {m["name"]: m for m in d["models"]}
    m4, truth, m1 = by["m4"], d["truth"], by["m1"]
    names = [n for n in ("a1", "a2", "b1", "b2", "p1") if n in m4["std"]]
    worst = max(abs(m4["params"][n] - truth[n]) / m4["std"][n] for n in names)
    return {
        "figures:table1": _identify_table(d["models"], d["selected"], PAPER_TABLE1_ISE),
        "figure:table1_m4_std": (
            "true plant: "
            + ", ".join(f"{n} {truth[n]:g}" for n in names)
            + "; standard errors of model 4: "
            + ", ".join(f"{m4['std'][n]:.2g}" for n in names)
            + f" — every estimate within {worst:.1f} standard errors of the truth"
        ),
        "figure:table1_time": (
            f"The six fits with validation take {d['total_wall_s']:.1f} s; the whole command (two "
            f"simulated-board runs, 13 plots, start-up) {d['wall_s']:.0f} s ({where(rec, short=True)})"
        ),
        "figure:table1_m1": (
            f"LM stops on the `{m1['solver']['termination']}` rule after {m1['solver']['iterations']} "
            f"iterations at a1 ≈ {m1['params']['a1']:.1e}"
        ),
    }


@section(
    "identify_table1",
    "mixed",
    ("figures:table1", "figure:table1_m4_std", "figure:table1_time", "figure:table1_m1"),
    tuple(f"identify_table1_{n}.png" for n in ("comparison", "m1_fit", "m2_fit", "m4_fit", "m4_residuals")),
)
def run_identify_table1(r: Run) -> dict:
    out = r.tmp / "table1"
    wall, _, _ = r.tc("identify", "configs/identify/paper_table1.yaml", "--out", str(out))
    for n in ("comparison", "m1_fit", "m2_fit", "m4_fit", "m4_residuals"):
        copy_image(out / f"{n}.png", f"identify_table1_{n}.png")
    import yaml

    truth = yaml.safe_load((REPO / "configs" / "models" / "paper_table1_model4.yaml").read_text())["params"]
    return {**_identify_keep(json.loads((out / "result.json").read_text())), "truth": truth, "wall_s": wall}


def render_identify_synthetic(d: dict, rec: dict) -> dict[str, str]:
    by = {m["name"]: m for m in d["models"]}
    return {
        "figure:table1_synthetic": ", ".join(
            f"{n} ISE {by[n]['ise']:.{2 if by[n]['ise'] < 10 else 1 if by[n]['ise'] < 1000 else 0}f}"
            for n in ("m4", "m3", "m1", "m2")
        )
    }


@section("identify_synthetic", "seeded", ("figure:table1_synthetic",))
def run_identify_synthetic(r: Run) -> dict:
    out = r.tmp / "synthetic"
    r.tc("identify", "configs/identify/paper_table1_synthetic.yaml", "--no-plots", "--out", str(out))
    return _identify_keep(json.loads((out / "result.json").read_text()))


def render_identify_network(d: dict, rec: dict) -> dict[str, str]:
    by = {m["name"]: m for m in d["models"]}
    m4, m5 = by["m4"], by["m5"]
    return {
        "figures:table1_network": _identify_table(d["models"], d["selected"], None),
        "figure:network_m5_vs_m4": (
            f"{m5['ise']:.2f} vs {m4['ise']:.2f}, like the paper's 17.84 vs 18.43) but "
            f"*{'worse' if m5['validation'][0]['ise_c2s'] > m4['validation'][0]['ise_c2s'] else 'better'}* "
            f"on the held-out record ({m5['validation'][0]['ise_c2s']:.2f} vs "
            f"{m4['validation'][0]['ise_c2s']:.2f}"
        ),
    }


@section(
    "identify_network",
    "seeded",
    ("figures:table1_network", "figure:network_m5_vs_m4"),
    ("identify_chip_network_m4_fit.png", "identify_chip_network_comparison.png"),
)
def run_identify_network(r: Run) -> dict:
    out = r.tmp / "network"
    r.tc("identify", "configs/identify/chip_network_table1.yaml", "--out", str(out))
    copy_image(out / "m4_fit.png", "identify_chip_network_m4_fit.png")
    copy_image(out / "comparison.png", "identify_chip_network_comparison.png")
    return _identify_keep(json.loads((out / "result.json").read_text()))


def render_real_record(d: dict, rec: dict) -> dict[str, str]:
    return {
        "figures:real_record": verbatim(d["output"]),
        "figure:real_record_zoh": f"{d['zoh_fit']:.1f} % instead of {d['linear_fit']:.1f} %",
    }


@section("real_record", "mixed", ("figures:real_record", "figure:real_record_zoh"))
def run_real_record(r: Run) -> dict:
    r.script("real_record_example", "--out", str(r.tmp / "out" / "real_record"))
    flags = ["--data", "out/real_record/arduino.csv", "--time-column", "time_s", "--input-column", "pwm"]
    flags += ["--output-column", "temp_F", "--input-unit", "PWM", "--output-unit", "degF"]
    _, text, _ = r.tc("identify", *flags, cwd=r.tmp)
    _, zoh, _ = r.tc("identify", *flags, "--resample", "zoh", "--no-plots", "--out", "out/zoh", cwd=r.tmp)
    fit = r"^selected: .*?validation fit ([\d.]+) %"
    cmd = "$ thermo-casadi identify " + " ".join(flags[:6]) + " \\\n      " + " ".join(flags[6:])
    return {
        "output": cmd + "\n" + text.rstrip(),
        "linear_fit": float(grab(fit, text, "real record").group(1)),
        "zoh_fit": float(grab(fit, zoh, "real record, zoh").group(1)),
    }


# ---- the board's experiment (board.md)


def render_experiment(d: dict, rec: dict) -> dict[str, str]:
    s = d["summary"]
    return {
        "figure:experiment_network": (
            f"lock-step, {d['wall_s']:.0f} s on {where(rec, short=True)} for {s['duration_s']:.0f} s of "
            "data, "
            f"{s['samples']} samples; {s['temperature_c']['min']:.1f} .. {s['temperature_c']['max']:.1f} °C, "
            f"heater {s['voltage_v']['min']:.1f} .. {s['voltage_v']['max']:.1f} V"
        )
    }


@section("experiment", "mixed", ("figure:experiment_network",), ("board_pi_identification_chip_network.png",))
def run_experiment(r: Run) -> dict:
    out = r.tmp / "exp"
    wall, _, _ = r.tc(
        "experiment",
        "configs/experiments/pi_identification.yaml",
        "--plant",
        "configs/plants/chip_network.yaml",
        "--out",
        str(out),
        "--quiet",
    )
    copy_image(out / "pi_identification.png", "board_pi_identification_chip_network.png")
    summary = json.loads((out / "pi_identification.json").read_text())
    summary.pop("files", None)
    return {"summary": summary, "wall_s": wall}


# ---- the board's calibration window and the network plant's numbers (board.md)


def render_board_numbers(d: dict, rec: dict) -> dict[str, str]:
    c, n = d["calibration"], d["network"]
    on, off = n["fan_on"], n["fan_off"]
    return {
        "figure:cal_resolution": (
            f"~{c['codes_per_c']} codes/°C ({c['c_per_code']:.4f} °C per code) over "
            f"{c['window_c'][0]:.0f}..+{c['window_c'][1]:.0f} °C"
        ),
        "figure:cal_window": f"{c['window_ohm'][0]:.1f} .. {c['window_ohm'][1]:.1f} Ω",
        "figures:film46": verbatim(d["film46"]),
        "figure:network_small_signal": (
            "poles " + " and ".join(f"{p:.3f}" for p in reversed(on["poles_per_s"])) + " 1/s, zero "
            f"{on['zero_per_s']:.3f} 1/s, DC gain {on['dc_gain_c_per_v2']:.2f} °C/V², as model 4. Fan off: "
            "poles " + " and ".join(f"{p:.3f}" for p in reversed(off["poles_per_s"])) + " 1/s, "
            f"{off['dc_gain_c_per_v2']:.1f} °C/V²"
        ),
        "figure:network_hot": (
            f"{n['at_3v5']['gain_c_per_v2']:.1f} °C/V² at 3.5 V, {n['at_3v5']['temperature_c']:.0f} °C"
        ),
        "figure:model4_hot": f"{n['model4_at_3v5_c']:.0f} °C at 3.5 V",
        "figure:network_95c": f"~{n['volts_for_95c']:.2f} V",
        "figure:network_at_limit": f"{n['temperature_at_v_max_c']:.0f} °C at its {n['v_max_v']:g} V limit",
    }


@section(
    "board_numbers",
    "seeded",
    (
        "figure:cal_resolution",
        "figure:cal_window",
        "figures:film46",
        "figure:network_small_signal",
        "figure:network_hot",
        "figure:model4_hot",
        "figure:network_95c",
        "figure:network_at_limit",
    ),
)
def run_board_numbers(r: Run) -> dict:
    _, out, _ = r.script("board_numbers")
    return json.loads(out)


# ---- firmware (firmware.md): sizes from sdcc, cycles from s51 (simulated: no machine dependence)


def render_firmware(d: dict, rec: dict) -> dict[str, str]:
    b = d["build"]
    return {
        "figures:firmware_build": verbatim(d["build_output"]),
        "figure:firmware_size": (
            f"{b['code_bytes']} bytes of code and {b['variables_bytes']} bytes below the stack"
        ),
        "figures:firmware_cycles": verbatim(d["cycles_output"]),
        "figure:firmware_exchange": (
            f"{d['cycles']['exchange_cycles'] / d['cycles']['sample_cycles'] * 100:.1f} %"
        ),
    }


@section(
    "firmware",
    "seeded",
    ("figures:firmware_build", "figure:firmware_size", "figures:firmware_cycles", "figure:firmware_exchange"),
    note=(
        "Seeded: sizes from sdcc, cycles simulated by s51, independent of the machine and its load "
        "(the cycle counts move a little between runs: where the byte arrivals and timer ticks fall)."
    ),
)
def run_firmware(r: Run) -> dict:
    _, build, _ = r.tc("firmware", "build", "configs/boards/at89c2051.yaml", "--out", str(r.tmp / "fw"))
    m = grab(r"code (\d+)/\d+ bytes, internal RAM \d+/\d+ bytes \((\d+) variables", build, "firmware build")
    _, cycles, _ = r.script("firmware_cycles", "configs/boards/at89c2051.yaml")
    lines = cycles.rstrip().splitlines()
    return {
        "build_output": build.splitlines()[0],
        "build": {"code_bytes": int(m.group(1)), "variables_bytes": int(m.group(2))},
        "cycles_output": "\n".join(line for line in lines if not line.startswith("{")),
        "cycles": json.loads(lines[-1]),
    }


def render_s51_uart(d: dict, rec: dict) -> dict[str, str]:
    return {"figures:s51_uart": verbatim(d["output"])}


@section("s51_uart", "timing", ("figures:s51_uart",))
def run_s51_uart(r: Run) -> dict:
    _, out, _ = r.script("s51_uart_speed")
    return {"output": out.rstrip()}


# ---- the paper's Figs. 10-12 in simulation (control.md)


def render_control(d: dict, rec: dict) -> dict[str, str]:
    aw = d["antiwindup"]
    kinds = ("conditional", "back_calculation", "none")
    rows = ["| step | overshoot, conditional | back-calculation | no anti-windup |", "|---|---|---|---|"]
    for i, step in enumerate(aw["steps"]["conditional"]):
        cells = [f"{aw['steps'][k][i]['overshoot_c']:.2f} °C" for k in kinds]
        what = " (undershoot)" if step["to_c"] < step["from_c"] else ""
        rows.append(f"| {step['from_c']:.0f} → {step['to_c']:.0f} °C{what} | " + " | ".join(cells) + " |")
    lin = d["linearization"]
    small = [
        "| +2 °C step at | linearizing: rise (s) | linear PI on v: rise (s) | linear PI: RMS deviation from "
        "the design |"
    ]
    small.append("|---|---|---|---|")
    for level in ("55", "72", "95"):
        a, b = lin["small_steps"]["linearizing"][level], lin["small_steps"]["linear_v"][level]
        small.append(
            f"| {level} °C | {a['rise_time_s']:.2f} | {b['rise_time_s']:.2f} | "
            f"{lin['rms_deviation'][level]:.3f} |"
        )
    big = ["| step | linearizing: overshoot, settling (±0.5 °C) | linear PI on v |", "|---|---|---|"]
    for a, b in zip(lin["large_steps"]["linearizing"], lin["large_steps"]["linear_v"], strict=True):
        big.append(
            f"| {a['from_c']:.0f} → {a['to_c']:.0f} °C | {a['overshoot_c']:.2f} °C, "
            f"{a['settling_time_s']:.2f} s | "
            f"{b['overshoot_c']:.2f} °C, {b['settling_time_s']:.2f} s |"
        )
    f10 = d["fig10_delay"]

    def rates(m: dict) -> str:
        return f"{m['mean_heating_c_per_s']:.1f} / {m['mean_cooling_c_per_s']:.1f} °C/s"

    dflt, paper, nodelay = f10["default"], f10["paper"], f10["paper_no_delay"]
    return {
        "figure:fig10_delay": (
            f"heating {dflt['mean_heating_c_per_s']:.1f} °C/s, cooling {dflt['mean_cooling_c_per_s']:.1f} "
            "°C/s "
            f"(10-90 %, mean), overshoot {dflt['worst_overshoot_c']:.2f} °C, error from 3 s after each step "
            f"{dflt['worst_error_after_s_c']:.2f} °C; the paper's PI in the same loop: {rates(paper)}, "
            "overshoot "
            f"{paper['worst_overshoot_c']:.2f} °C, error {paper['worst_error_after_s_c']:.2f} °C"
        ),
        "figure:default_blind_delay": f"{f10['default_blind']['worst_overshoot_c']:.2f} °C",
        "figure:paper_pi_delay": (
            f"{paper['worst_overshoot_c']:.2f} °C instead of {nodelay['worst_overshoot_c']:.2f} °C on Fig. "
            "10's "
            "set points on the paper's model"
        ),
        "figures:antiwindup": "\n".join(rows),
        "figure:kc_v": f"kc_v = {lin['kc_v_per_c']:.4f} V/°C",
        "figures:linearization": "\n".join(small)
        + "\n\nThe linearizing PI's three normalised responses differ by at most "
        + f"{lin['linearizing_spread']:.1e}."
        + "\n\n"
        + "\n".join(big),
    }


@section(
    "control",
    "seeded",
    (
        "figures:antiwindup",
        "figure:kc_v",
        "figures:linearization",
        "figure:fig10_delay",
        "figure:paper_pi_delay",
        "figure:default_blind_delay",
    ),
    ("control_antiwindup.png", "control_linearization.png"),
)
def run_control(r: Run) -> dict:
    out = r.tmp / "control"
    r.script("control_figures", "--out", str(out))
    for name in ("control_antiwindup.png", "control_linearization.png", "control_figures.json"):
        copy_image(out / name, name)
    return json.loads((out / "control_figures.json").read_text())


# ---- the generated C of the paper's controller (control.md)


def render_codegen(d: dict, rec: dict) -> dict[str, str]:
    return {
        "figure:codegen_size": (
            f"~{d['lines']} lines and compiles to {d['text_bytes'] / 1000:.1f} kB of code (`gcc -O2`, "
            f"{d['arch']}), {'zero' if d['work'] == [0, 0] else d['work']} work arrays"
        )
    }


@section("codegen", "seeded", ("figure:codegen_size",))
def run_codegen(r: Run) -> dict:
    out = r.tmp / "codegen"
    r.tc("codegen", "--controller", "paper", "--out", str(out))
    (src,) = out.glob("*.c")
    header = src.with_suffix(".h").read_text()
    work = [int(grab(rf"#define \w+_SZ_{w} (\d+)", header, "codegen header").group(1)) for w in ("IW", "W")]
    r.cmd(["gcc", "-O2", "-std=c99", "-c", "-o", str(out / "law.o"), str(src)])
    _, size, _ = r.cmd(["size", str(out / "law.o")])
    return {
        "lines": len(src.read_text().splitlines()),
        "text_bytes": int(size.splitlines()[1].split()[0]),
        "arch": platform.machine(),
        "work": work,
    }


# ---- the demo, a 30-cycle run, the GUI


def render_demo(d: dict, rec: dict) -> dict[str, str]:
    c = d["compare_fig10"]
    label = {
        "paper": "`paper` (Fig. 10)",
        "paper_no_antiwindup": "`paper_no_antiwindup` (Fig. 11)",
        "linear_pi": "`linear_pi`, tuned at 55 °C (Fig. 12)",
        "default": "**`default` (ours)**",
        "mpc": "**`mpc`** ([optimal.md](optimal.md))",
    }
    rows = [
        "| controller | heating (10-90 %) | cooling | worst overshoot | worst error from 3 s after a step | "
        "settling (±0.5 °C) / minimum time, mean / worst |",
        "|---|---|---|---|---|---|",
        "| paper's target | ~36 °C/s | ~−22 °C/s | ≤ 0.8 °C | < ±0.1 °C | |",
    ]
    for law in ("paper", "paper_no_antiwindup", "linear_pi", "default", "mpc"):
        m = c[law]
        rows.append(
            f"| {label[law]} | {m['mean_heating_c_per_s']:+.1f} °C/s | {m['mean_cooling_c_per_s']:+.1f} "
            "°C/s | "
            f"{m['worst_overshoot_c']:.2f} °C | {m['worst_error_after_s_c']:.3f} °C | "
            f"{m['mean_time_ratio']:.2f} / {m['worst_time_ratio']:.2f} |"
        )
    g, dm, mpc = d["gains"], c["default"], c["mpc"]
    st = d["mpc_solve"]
    return {
        "figure:demo_s": f"about {d['wall_s']:.0f} s on a {machine_label(rec)}",
        "figure:default_fig10": (
            f"{dm['mean_heating_c_per_s']:.1f} °C/s up, {-dm['mean_cooling_c_per_s']:.1f} °C/s down, "
            "overshoot "
            f"{dm['worst_overshoot_c']:.2f} °C, error {dm['worst_error_after_s_c']:.3f} °C from 3 s after "
            "each "
            "step on the demo's Fig. 10 run"
        ),
        "figures:fig10_controllers": "\n".join(rows),
        "figure:demo_gains": f"{g['kc']:.4f} / {g['ti_s']:.4f} s",
        "figure:demo_mpc_fig10": (
            f"mean {mpc['mean_time_ratio']:.2f}x, worst {mpc['worst_time_ratio']:.2f}x; solve time median "
            f"{st['median_ms']:.2f} ms, p99 {st['p99_ms']:.2f} ms ({st['backend']}; {where(rec, short=True)})"
        ),
    }


@section(
    "demo",
    "mixed",
    (
        "figure:demo_s",
        "figure:default_fig10",
        "figures:fig10_controllers",
        "figure:demo_gains",
        "figure:demo_mpc_fig10",
    ),
    ("fig10_12_compare.png", "short_pcr_report.png"),
)
def run_demo(r: Run) -> dict:
    out = r.tmp / "demo"
    wall, _, _ = r.tc("demo", "--out", str(out))
    copy_image(out / "06_compare" / "compare.png", "fig10_12_compare.png")
    copy_image(out / "05_runs" / "short_pcr" / "report.png", "short_pcr_report.png")
    summary = json.loads((out / "summary.json").read_text())
    mpc = json.loads((out / "06_compare" / "mpc" / "metrics.json").read_text())["controller"]
    return {
        "wall_s": wall,
        "gains": summary["gains"],
        "compare_fig10": summary["compare_fig10"],
        "mpc_solve": {k: mpc[k] for k in ("median_ms", "p99_ms", "max_ms", "backend")},
    }


def render_run30(d: dict, rec: dict) -> dict[str, str]:
    m = d["run"]
    return {
        "figure:run30_s": f"~{d['wall_s']:.0f} s ({machine_label(rec)})",
        "figure:pcr_run30": (
            f"30 cycles of 95 / 55 / 72 °C ({m['total_time_s']:,.0f} s of program, {m['samples']:,} "
            "samples) run in "
            f"{d['wall_s']:.0f} s on the lock-step board ({m['total_time_s'] / d['wall_s']:.0f}× real time "
            "on "
            f"{where(rec, short=True)}, start-up and C compile included): heating "
            f"{m['mean_heating_c_per_s']:+.1f} °C/s, "
            f"cooling {m['mean_cooling_c_per_s']:+.1f} °C/s (mean over the program's transitions), worst "
            "overshoot "
            f"{m['worst_overshoot_c']:.3f} °C, worst error from 3 s after each step "
            f"{m['worst_error_after_s_c']:.3f} °C"
        ),
    }


@section("run30", "mixed", ("figure:run30_s", "figure:pcr_run30"))
def run_run30(r: Run) -> dict:
    out = r.tmp / "run30"
    wall, _, _ = r.tc("run", "standard_3step", "--out", str(out))
    run = json.loads((out / "metrics.json").read_text())["run"]
    keep = ("total_time_s", "samples", "mean_heating_c_per_s", "mean_cooling_c_per_s", "worst_overshoot_c")
    return {"wall_s": wall, "run": {k: run[k] for k in (*keep, "worst_error_after_s_c")}}


def render_gui(d: dict, rec: dict) -> dict[str, str]:
    if d.get("status") is None:
        run = "the run folder had no metrics yet when the window closed"
    else:
        trip = f" ({d['trip']['reason']}: {d['trip']['detail']})" if d.get("trip") else ""
        late = d.get("jitter_ms") or {}
        run = (
            f"the run behind it ended `{d['status']}`{trip}, loop lateness p99 "
            f"{late.get('p99', float('nan')):.2f} ms, max {late.get('max', float('nan')):.1f} ms, "
            f"{d.get('overruns')} overrun(s)"
        )
    return {"figure:gui_shot": f"taken {rec['at']} on {where(rec, short=True)}; {run}"}


@section("gui", "timing", ("figure:gui_shot",), ("gui.png",))
def run_gui(r: Run) -> dict:
    if shutil.which("Xvfb") is None:
        raise RuntimeError("Xvfb not installed")
    display = f":{90 + os.getpid() % 50}"
    xvfb = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1400x900x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(1.0)
        argv = [PY, "-m", "thermo_casadi", "gui", "--program", "paper_fig10", "--autostart"]
        argv += ["--screenshot", str(IMG / "gui.png"), "--screenshot-after", "12", "--quit-after", "12.5"]
        argv += ["--no-dialogs", "--out", str(r.tmp / "gui")]
        r.cmd(argv, env={"DISPLAY": display})
    finally:
        xvfb.terminate()
        xvfb.wait(5)
    found = sorted((r.tmp / "gui").glob("*/metrics.json"))
    if not found:
        return {"status": None}
    metrics = json.loads(found[-1].read_text())
    return {
        "status": metrics.get("status"),
        "trip": metrics.get("trip"),
        "jitter_ms": metrics["run"].get("jitter_ms"),
        "overruns": metrics["run"].get("overruns"),
    }


# ---- issue 8's MPC targets (optimal.md)


def render_mpc_targets(d: dict, rec: dict) -> dict[str, str]:
    def fmt(x: float | None, digits: int = 2) -> str:
        return "-" if x is None else f"{x:.{digits}f}"

    rows = [
        "| controller | transition | t_min | settle(±0.1 °C) / t_min | overshoot | hold error | final error |"
    ]
    rows.append("|---|---|---|---|---|---|---|")
    nominal = [r for r in d["runs"] if r["plant"] == "paper_table1_model4"]
    for r in nominal:
        for t in r["transitions"]:
            rows.append(
                f"| {r['controller']} | {t['from_c']:g}->{t['to_c']:g} | {t['min_time_s']:.3f} s | "
                f"{fmt(t['ratio'])} | {fmt(t['overshoot_c'])} °C | {fmt(t['hold_error_c'])} °C | "
                f"{fmt(t['final_error_c'], 3)} °C |"
            )
    mism = [
        "| MPC on the plant | settle / t_min | worst overshoot | worst \\|final error\\| | noise-free (run "
        "metrics): overshoot, error from min + 1 s |"
    ]
    mism.append("|---|---|---|---|---|")
    for r in d["runs"]:
        if r["controller"] != "mpc":
            continue
        ratios = [t["ratio"] for t in r["transitions"] if t["ratio"] is not None]
        finals = [abs(t["final_error_c"]) for t in r["transitions"] if t["final_error_c"] is not None]
        over = [t["overshoot_c"] for t in r["transitions"] if t["overshoot_c"] is not None]
        true = r["true"]
        mism.append(
            f"| {r['plant']} | {min(ratios):.2f}-{max(ratios):.2f} | {max(over):.2f} °C | {max(finals):.3f} "
            "°C | "
            f"{fmt(true.get('worst_true_overshoot_c'), 3)} °C, "
            f"{fmt(true.get('worst_true_error_after_min_1s_c'), 3)} °C |"
        )
    mpc = next(r for r in nominal if r["controller"] == "mpc")
    tr = mpc["transitions"]
    ratio = max(t["ratio"] for t in tr)
    over = max(t["overshoot_c"] for t in tr)
    hold = max(t["hold_error_c"] for t in tr)
    true_hold = mpc["true"]["worst_true_error_after_min_1s_c"]
    final = max(
        abs(t["final_error_c"]) for r in d["runs"] if r["controller"] == "mpc" for t in r["transitions"]
    )

    def yes(ok: bool) -> str:
        return "yes" if ok else "**no**"

    against = [
        "| target | MPC, this run | met? |",
        "|---|---|---|",
        f"| each transition within 1.25 x its minimum time | worst {ratio:.2f} | {yes(ratio <= 1.25)} |",
        f"| overshoot <= 0.3 C | worst {over:.2f} C measured | {yes(over <= 0.3)} |",
        f"| hold error <= 0.05 C from 1.25 t_min on | worst {hold:.2f} C *measured*; "
        f"{true_hold:.3f} C on the plant's noise-free temperature (from t_min + 1 s) | "
        f"measured: {yes(hold <= 0.05)}; noise-free: "
        f"{yes(true_hold <= 0.05)} |",
        f"| no steady offset when plant != model | final error <= {final:.3f} C on every hold of every plant "
        f"above | {yes(final <= 0.02)} (<= 0.02 C) |",
    ]
    lims = mpc["run_limits"]
    ratios = [t["time_ratio"] for t in lims]
    return {
        "figures:mpc_targets": "\n".join(rows),
        "figures:mpc_mismatch": "\n".join(mism),
        "figures:mpc_against": "\n".join(against),
        "figure:mpc_actual_limits": (
            f"reaches {min(ratios):.2f}-{max(ratios):.2f} on every Fig. 10 transition of model 4: "
            + ", ".join(f"{t['from_c']:.0f} -> {t['to_c']:.0f} C {t['min_time_s']:.3f} s" for t in lims)
        ),
        "figure:actual_limit_9555": next(
            f"{t['min_time_s']:.3f} s" for t in lims if (t["from_c"], t["to_c"]) == (95.0, 55.0)
        ),
    }


@section(
    "mpc_targets",
    "seeded",
    (
        "figures:mpc_targets",
        "figures:mpc_mismatch",
        "figures:mpc_against",
        "figure:mpc_actual_limits",
        "figure:actual_limit_9555",
    ),
    ("mpc_compare.png",),
)
def run_mpc_targets(r: Run) -> dict:
    out = r.tmp / "mpc_targets"
    r.script("mpc_targets", "--out", str(out))
    copy_image(out / "compare.png", "mpc_compare.png")
    runs = json.loads((out / "targets.json").read_text())
    for run in runs:
        metrics = json.loads((out / f"{run['controller']}_{run['plant']}" / "metrics.json").read_text())
        run["true"] = {
            k: metrics["run"].get(k) for k in ("worst_true_overshoot_c", "worst_true_error_after_min_1s_c")
        }
        run["run_limits"] = [
            {k: t.get(k) for k in ("from_c", "to_c", "min_time_s", "time_ratio")}
            for t in metrics["transitions"]
            if not t.get("warmup")
        ]
        run.pop("solve_time", None)
    return {"runs": runs}


# ---- robustness studies (robustness.md): 1,000-chip batches, seeded

ROBUST_ROWS = {
    "overshoot": r"overshoot \(C\)",
    "hold": r"hold error from 3 s after a step \(C\)",
    "hold_min": r"hold error from minimum time \+ 1 s \(C\)",
    "settling": r"settling time / minimum time \(x\)",
    "cycle": r"cycle time \(s\)",
}

#: (name, spread file, seed, samples, extra arguments) of each study.
ROBUST_STUDIES = [
    ("before", "paper_batch", 1, 1000, []),
    ("after", "paper_batch", 1, 1000, ["--tune"]),
    ("mass_r0_paper", "model4_mass_r0", 2, 1000, ["--controller", "paper"]),
    ("mass_r0_default", "model4_mass_r0", 2, 1000, ["--controller", "default"]),
    (
        "mass_r0_robust",
        "model4_mass_r0",
        2,
        1000,
        ["--controller", "default:configs/robustness/robust_default_gains.json"],
    ),
    ("network", "network_batch", 0, 20, []),
]


def _robust_summary(text: str) -> dict:
    m = grab(r"in spec: (\d+) of (\d+) chips", text, "robustness summary")
    out: dict = {"in_spec": int(m.group(1)), "run": int(m.group(2))}
    for key, label in ROBUST_ROWS.items():
        row = grab(rf"^{label}\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)", text, f"robustness {key}")
        out[key] = dict(zip(("p5", "p50", "p95", "max"), map(float, row.groups()), strict=True))
    return out


def render_robustness(d: dict, rec: dict) -> dict[str, str]:
    s, t = d["studies"], d["tuned"]

    def frac(x: dict) -> str:
        return f"{x['in_spec']} = {x['in_spec'] / x['run'] * 100:.1f} %"

    def q(x: dict, key: str, which: tuple, digits: int = 3) -> str:
        return " / ".join(f"{x[key][w]:.{digits}f}" for w in which)

    b, a = s["before"], s["after"]
    rows = [
        f"| 1,000 chips, `paper_fig10` | ITSE gains (kc {t['itse_kc']:.3f}, ti {t['itse_ti']:.3f} s) | "
        f"robust gains (kc {t['kc']:.3f}, ti {t['ti_s']:.3f} s) |",
        "|---|---|---|",
        f"| **in spec** | **{frac(b)}** | **{frac(a)}** |",
        f"| overshoot p50 / p95 / max (°C) | {q(b, 'overshoot', ('p50', 'p95', 'max'))} | "
        f"{q(a, 'overshoot', ('p50', 'p95', 'max'))} |",
        f"| hold error from 3 s, p50 / p95 / max (°C) | {q(b, 'hold', ('p50', 'p95', 'max'))} | "
        f"{q(a, 'hold', ('p50', 'p95', 'max'))} |",
        f"| hold error from minimum time + 1 s, p50 / p95 (°C) | {q(b, 'hold_min', ('p50', 'p95'))} | "
        f"{q(a, 'hold_min', ('p50', 'p95'))} |",
        f"| settling / minimum time, p50 / p95 | {q(b, 'settling', ('p50', 'p95'), 2)} | "
        f"{q(a, 'settling', ('p50', 'p95'), 2)} |",
        f"| cycle time p50 (s) | {b['cycle']['p50']:.1f} | {a['cycle']['p50']:.1f} |",
    ]
    grid = sorted(t["grid"], key=lambda g: -g["fraction_in_spec"])
    best, others = grid[0], grid[1:4]
    itse = min(t["grid"], key=lambda g: abs(g["kc"] - t["itse_kc"]) + abs(g["ti_s"] - t["itse_ti"]))
    training = (
        f"The training batch ({t['training_samples']} chips, seed {t['training_seed']}) put "
        f"{best['fraction_in_spec'] * 100:.1f} % in spec with kc {best['kc']:.3f} (x "
        f"{best['kc'] / t['itse_kc']:.2f}) "
        f"at ti {best['ti_s']:.3f} s; the next grid points: "
        + ", ".join(
            f"kc {g['kc']:.3f}, ti {g['ti_s']:.3f} s: {g['fraction_in_spec'] * 100:.1f} %" for g in others
        )
        + f"; the ITSE gains themselves scored {itse['fraction_in_spec'] * 100:.1f} % there"
    )
    mass = [
        "| controller | in spec | overshoot p50 / max (°C) | hold error from 3 s p50 / max (°C) |",
        "|---|---|---|---|",
    ]
    label = {
        "mass_r0_paper": "`paper` (the paper's linearizing PI, ITSE gains)",
        "mass_r0_default": "`default` (ITSE gains)",
        "mass_r0_robust": "`default` with the robust gains",
    }
    for key, text in label.items():
        x = s[key]
        mass.append(
            f"| {text} | **{x['in_spec'] / x['run'] * 100:.1f} %** | {q(x, 'overshoot', ('p50', 'max'))} | "
            f"{q(x, 'hold', ('p50', 'max'))} |"
        )
    n, p = s["network"], s["mass_r0_paper"]
    return {
        "figures:robust_tune": "\n".join(rows),
        "figure:robust_training": training,
        "figure:robust_before_frac": f"{b['in_spec'] / b['run'] * 100:.1f} %",
        "figure:robust_after_rest": f"{100 - a['in_spec'] / a['run'] * 100:.1f} %",
        "figures:robust_mass_r0": "\n".join(mass),
        "figure:robust_paper_overshoot": f"{p['overshoot']['p5']:.1f}-{p['overshoot']['max']:.1f} °C",
        "figure:robust_network": (
            f"no result: the command refuses the batch before it runs (`{n['refused']}`)"
            if "refused" in n
            else f"**{n['in_spec']} of {n['run']}** chips in spec (hold error from 3 s "
            f"{n['hold']['p5']:.2f}-{n['hold']['max']:.2f} °C, p5 to max)"
        ),
        "figure:robust_shipped": (
            f"the same gains to 0.1 % (shipped kc {t['shipped_kc']:.4f}, ti {t['shipped_ti']:.4f} s)"
            if abs(t["shipped_kc"] / t["kc"] - 1) < 1e-3 and abs(t["shipped_ti"] / t["ti_s"] - 1) < 1e-3
            else f"kc {t['shipped_kc']:.3f}, ti {t['shipped_ti']:.3f} s "
            f"(this run found kc {t['kc']:.3f}, ti {t['ti_s']:.3f} s)"
        ),
    }


@section(
    "robustness",
    "seeded",
    (
        "figures:robust_tune",
        "figure:robust_training",
        "figure:robust_before_frac",
        "figure:robust_after_rest",
        "figures:robust_mass_r0",
        "figure:robust_paper_overshoot",
        "figure:robust_network",
        "figure:robust_shipped",
    ),
)
def run_robustness(r: Run) -> dict:
    studies = {}
    for name, spread, seed, samples, extra in ROBUST_STUDIES:
        out = r.tmp / name
        args = [
            "--spread",
            f"configs/robustness/{spread}.yaml",
            "--samples",
            str(samples),
            "--seed",
            str(seed),
        ]
        _, _, status = r.tc("robustness", *args, *extra, "--workers", "1", "--out", str(out), check=False)
        if status != 0:  # a refusal is a result too (its one-line message), anything else a failure
            lines = [line for line in r.last_stderr.splitlines() if line.startswith("thermo-casadi: error:")]
            if status != 2 or not lines:
                raise RuntimeError(f"robustness {name} exited {status}:\n{r.last_stderr[-2000:]}")
            studies[name] = {"refused": lines[-1].removeprefix("thermo-casadi: error: ")}
            continue
        studies[name] = _robust_summary((out / "summary.txt").read_text())
    tuned = json.loads((r.tmp / "after" / "tuned_gains.json").read_text())
    shipped = json.loads((REPO / "configs" / "robustness" / "robust_default_gains.json").read_text())
    itse = json.loads((r.tmp / "before" / "robustness.json").read_text())["controller"]
    return {
        "studies": studies,
        "tuned": {
            "kc": tuned["kc"],
            "ti_s": tuned["ti_s"],
            "grid": tuned["grid"],
            "training_samples": tuned["training"]["samples"],
            "training_seed": tuned["training"]["seed"],
            "itse_kc": itse["gains"]["kc"],
            "itse_ti": itse["gains"]["ti_s"],
            "shipped_kc": shipped["kc"],
            "shipped_ti": shipped["ti_s"],
        },
    }


# ---- issue 13's targets on the thermal-network plants (scripts/network_targets.py; control.md,
# identification.md): the tables are the script's own --markdown output

NETWORK_PLANTS = ("chip_network", "chip_network_50ohm")

#: (key in the demo's summary, label, scale to the label's unit, digits)
NETWORK_ROWS = (
    ("C1_j_per_k", "C1 (mJ/K)", 1e3, 5),
    ("C2_j_per_k", "C2 (mJ/K)", 1e3, 3),
    ("G12_w_per_k", "G12 (mW/K)", 1e3, 4),
    ("G1a_w_per_k", "G1a (mW/K, fan off)", 1e3, 5),
    ("G2a_w_per_k", "G2a (mW/K, fan off)", 1e3, 5),
    ("fan_factor", "fan_factor", 1.0, 5),
    ("ambient_c", "ambient (°C)", 1.0, 3),
)


def _network_models(markdown: str, plant: str) -> dict[str, float]:
    """The demo candidates' validation ISE / floor of one plant, from network_targets' tables."""
    part = markdown.split(f"**{plant}**", 1)[1].split("\n\n**", 1)[0]
    rows = re.findall(r"^\| (\w+)(?: \(selected\))? \| [\d.]+ \| ([\d.]+) \|$", part, re.M)
    return {name: float(ratio) for name, ratio in rows}


def render_network(d: dict, rec: dict) -> dict[str, str]:
    md = d["markdown"]
    ise = {p: _network_models(md, p) for p in NETWORK_PLANTS}
    label = {
        "network": "**network** (7 free)",
        "power_m1": "`input: power`, n=2, m=1",
        "v2_m1": "v², n=2, m=1",
        "v2_m2": "v², n=2, m=2 (the paper's model 4 structure)",
        "v2_m3": "v², n=2, m=3",
    }
    rows = [
        "| model | `chip_network.yaml` (100 Ω) val. ISE / floor "
        "| `chip_network_50ohm.yaml` (50 Ω, C2 x3, 20 °C) |",
        "|---|---|---|",
    ]
    selected = dict(re.findall(r"^\*\*(\w+)\*\* \(`[^`]+`\): selected model (\w+)", md, re.M))
    for name, text in label.items():
        cells = []
        for p in NETWORK_PLANTS:
            x = ise[p].get(name)
            cell = "-" if x is None else f"{x:.2f}" if x < 10 else f"{x:.0f}"
            cells.append(f"**{cell}** (selected)" if selected.get(p) == name else cell)
        rows.append(f"| {text} | {cells[0]} | {cells[1]} |")
    est = [
        "| parameter | 100-Ω chip: estimate | truth | 50-Ω chip: estimate | truth |",
        "|---|---|---|---|---|",
    ]
    for key, text, scale, digits in NETWORK_ROWS:
        cells = []
        for p in NETWORK_PLANTS:
            n = d["networks"][p]
            cells += [
                f"{n['estimated'][key] * scale:.{digits}f} ± {n['std'][key] * scale:.2g}",
                f"{n['truth'][key] * scale:g}",
            ]
        est.append(f"| {text} | " + " | ".join(cells) + " |")
    body = md.strip().replace("\nall targets met", "\n**All targets met.**")
    body = body.replace("\nsome targets NOT met", "\n**Some targets are NOT met.**")
    return {
        "figures:network_targets": body,
        "figures:network_ise": "\n".join(rows),
        "figures:network_estimates": "\n".join(est),
    }


@section("network", "mixed", ("figures:network_targets", "figures:network_ise", "figures:network_estimates"))
def run_network(r: Run) -> dict:
    out = r.tmp / "targets"
    _, md, status = r.script("network_targets", "--markdown", "--out", str(out), check=False)
    if status not in (0, 1):
        raise RuntimeError(f"network_targets exited {status}:\n{r.last_stderr[-2000:]}")
    networks = {}
    for plant in NETWORK_PLANTS:
        net = json.loads((out / plant / "summary.json").read_text())["network"]
        networks[plant] = {k: net[k] for k in ("estimated", "std", "truth")}
    return {"markdown": md, "networks": networks}


# ---- the benchmarks: each script's comparison against its baseline, verbatim

#: Benchmarks with their arguments (defaults unless a shorter run says as much).
BENCH_ARGS: dict[str, list[str]] = {
    "bench_simulate": [],
    "bench_control": [],
    "bench_identify": [],
    "bench_startup": ["--repeat", "3"],
    "bench_pcr": [],
    "bench_mpc": [],
    "bench_robustness": [],
    "bench_suite": ["--json", "{tmp}/bench_suite.json"],
    "bench_board": ["--json", "{tmp}/bench_board.json"],
}


def _bench(name: str) -> Callable[[Run], dict]:
    def run(r: Run) -> dict:
        wall, out, status = r.script(name, *[a.format(tmp=r.tmp) for a in BENCH_ARGS[name]], check=False)
        if status not in (0, 1):
            raise RuntimeError(f"{name} exited {status}")
        data = {"output": out.rstrip(), "exit": status, "wall_s": wall}
        if (r.tmp / f"{name}.json").exists():
            data["json"] = json.loads((r.tmp / f"{name}.json").read_text())
        return data

    return run


def _bench_block(name: str, d: dict) -> str:
    missed = " A floor was missed (exit 1)." if d["exit"] else ""
    return f"`python scripts/{name}.py`: {d['wall_s']:.0f} s.{missed}\n\n" + verbatim(d["output"])


def render_bench_simulate(d: dict, rec: dict) -> dict[str, str]:
    m = grab(r"(\d+) samples", d["output"], "bench_simulate")
    ours = float(grab(r"casadi mapaccum\) : +([\d.]+) ms", d["output"], "bench_simulate").group(1))
    return {
        "figures:bench_simulate": _bench_block("bench_simulate", d),
        "figure:sim_per_sample": (
            f"~{ours * 1e3 / int(m.group(1)):.2f} µs per sample ({where(rec, short=True)})"
        ),
    }


def render_bench_control(d: dict, rec: dict) -> dict[str, str]:
    us = float(grab(r"compiled C via ctypes +: +([\d.]+) us", d["output"], "bench_control").group(1))
    return {
        "figures:bench_control": _bench_block("bench_control", d),
        "figure:ctypes_call": f"~{us:.1f} µs a call on {where(rec, short=True)}",
    }


def render_bench_identify(d: dict, rec: dict) -> dict[str, str]:
    m = grab(r"(\d+) fits, \d+ rows, wall ([\d.]+) s, CPU ([\d.]+) s", d["output"], "bench_identify")
    return {
        "figures:bench_identify": _bench_block("bench_identify", d),
        "figure:search_time": (
            f"{m.group(1)} fits in {m.group(2)} s wall, {m.group(3)} s CPU ({where(rec, short=True)})"
        ),
    }


def render_bench_startup(d: dict, rec: dict) -> dict[str, str]:
    before = {**d["before"], "output": d["before"]["output"].replace(d["before"]["tree"], STARTUP_BEFORE)}
    return {
        "figures:bench_startup": _bench_block("bench_startup", d)
        + f"\n\nThe same on commit {STARTUP_BEFORE}, before the lazy imports (`git archive {STARTUP_BEFORE}` "
        f"unpacked, `--tree`), same run:\n\n" + verbatim(before["output"])
    }


#: The commit before the CLI's lazy imports (docs/architecture.md compares with it).
STARTUP_BEFORE = "a7c2d64"


def run_bench_startup(r: Run) -> dict:
    now = _bench("bench_startup")(r)
    old = r.tmp / STARTUP_BEFORE
    old.mkdir()
    archive = subprocess.run(["git", "archive", STARTUP_BEFORE], cwd=REPO, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(old)], input=archive.stdout, check=True)
    r.commands.append(f"git archive {STARTUP_BEFORE} | tar -x -C OLD")
    _, out, _ = r.script("bench_startup", *BENCH_ARGS["bench_startup"], "--tree", str(old))
    return {**now, "before": {"output": out.rstrip(), "tree": str(old)}}


def render_bench_pcr(d: dict, rec: dict) -> dict[str, str]:
    m = grab(r"loop overhead per sample +: p50 ([\d.]+) us, p99 ([\d.]+) us", d["output"], "bench_pcr")
    rate = float(grab(r"samples per second +: +([\d.]+)", d["output"], "bench_pcr").group(1))
    return {
        "figures:bench_pcr": _bench_block("bench_pcr", d),
        "figure:loop_overhead": f"p50 {float(m.group(1)):.0f} µs, p99 {float(m.group(2)):.0f} µs",
        "figure:pcr_rate": f"{rate:,.0f} samples/s on {where(rec, short=True)}",
    }


def render_bench_mpc(d: dict, rec: dict) -> dict[str, str]:
    return {"figures:bench_mpc": _bench_block("bench_mpc", d)}


def render_bench_robustness(d: dict, rec: dict) -> dict[str, str]:
    ratio = grab(
        r"RATIO batch / pty per core: ([\d,]+)x \(the figures' columns\), ([\d,]+)x \(all columns\), "
        r"([\d,]+)x \(first call\)",
        d["output"],
        "bench_robustness",
    )
    return {
        "figures:bench_robustness": _bench_block("bench_robustness", d),
        "figure:robustness_ratio": f"{ratio.group(1)}x per core keeping the figures' columns "
        f"({ratio.group(2)}x keeping every column, {ratio.group(3)}x on the first call)",
    }


def render_bench_suite(d: dict, rec: dict) -> dict[str, str]:
    parts = d["json"]["parts"]
    label = {
        "quick": ("quick, while you work", '`python -m pytest -q -m "not slow"`'),
        "all": ("all (the README's command, what `.ci/run` runs)", "`python -m pytest -q`"),
    }
    rows = [
        f"| part | command | tests | time (`python scripts/bench_suite.py`, {where(rec, short=True)}) |",
        "|---|---|---|---|",
    ]
    for key, (text, command) in label.items():
        r = parts[key]
        failed = (
            ""
            if r["exit"] == 0
            else f" (exit {r['exit']}: {r['summary']}; {', '.join(r.get('failed_tests') or [])})"
        )
        rows.append(
            f"| {text} | {command} | {r['passed']} | "
            f"{r['wall_s']:.0f} s wall, {r['cpu_s']:.0f} s CPU{failed} |"
        )
    return {"figures:bench_suite": "\n".join(rows)}


def render_bench_board(d: dict, rec: dict) -> dict[str, str]:
    rate = float(
        grab(
            r"closed loop \(PI\) through the full driver : +([\d.]+) samples/s", d["output"], "bench_board"
        ).group(1)
    )
    late = d["json"]["run_loop_lateness_ms"]
    rows = ["| case | run | p50 (ms) | p99 (ms) | max (ms) | samples > 2 ms |", "|---|---|---|---|---|---|"]
    label = {
        "idle_realtime": "no load added, real-time measures",
        "idle_baseline": "no load added, measures off (baseline)",
        "loaded_realtime": "every core loaded by the bench, real-time measures",
        "loaded_baseline": "every core loaded by the bench, measures off (baseline)",
    }
    for key, text in label.items():
        x = late[key]
        run = x.get("status", "?") + (f" ({x['trip']})" if x.get("trip") else "")
        rows.append(
            f"| {text} | {run} | {x['p50']:.3f} | {x['p99']:.3f} | {x['max']:.3f} | "
            f"{x['over_2ms']} of {x['samples']} |"
        )
    loaded = late["loaded_realtime"]
    met = loaded["p99"] < 2.0 and loaded.get("status") == "completed"
    why = (
        ""
        if loaded.get("status") == "completed"
        else f" (the run ended {loaded.get('status')} after {loaded['samples']} samples)"
    )
    return {
        "figures:bench_board": _bench_block("bench_board", d),
        "figure:lockstep_rate": f"{rate:,.0f} closed-loop samples/s on {where(rec, short=True)}",
        "figures:run_loop_lateness": "\n".join(rows)
        + f"\n\nIssue 14's target, loaded p99 < 2 ms over a whole run: **{'met' if met else 'not met'}** "
        f"in this run{why}.",
    }


for _name, _produces in {
    "bench_simulate": ("figures:bench_simulate", "figure:sim_per_sample"),
    "bench_control": ("figures:bench_control", "figure:ctypes_call"),
    "bench_identify": ("figures:bench_identify", "figure:search_time"),
    "bench_startup": ("figures:bench_startup",),
    "bench_pcr": ("figures:bench_pcr", "figure:loop_overhead", "figure:pcr_rate"),
    "bench_mpc": ("figures:bench_mpc",),
    "bench_robustness": ("figures:bench_robustness", "figure:robustness_ratio"),
    "bench_suite": ("figures:bench_suite",),
    "bench_board": ("figures:bench_board", "figure:lockstep_rate", "figures:run_loop_lateness"),
}.items():
    section(_name, "timing", _produces)(run_bench_startup if _name == "bench_startup" else _bench(_name))


# ---- the index of benchmarks.md: every section, when, how long


INDEX_KEY = "figures:run"


def render_index(store: dict) -> str:
    lines = ["| section | kind | when (UTC) | machine | wall |", "|---|---|---|---|---|"]
    for name in SECTIONS:
        rec = store.get("sections", {}).get(name)
        if rec is None:
            lines.append(f"| `{name}` | | never run | | |")
            continue
        lines.append(
            f"| `{name}` | {rec['kind']} | {rec['at']} | {where(rec, short=True)} | {rec['wall_s']:.0f} s |"
        )
    return (
        "Every figure of README.md and docs/ and the section that made it (`python scripts/figures.py "
        "--only SECTION` refreshes one):\n\n" + "\n".join(lines)
    )


# ---- running and rewriting


def load_store() -> dict:
    if STORE.exists():
        store = json.loads(STORE.read_text())
        if "sections" in store:
            return store
    return {"sections": {}}


def save_store(store: dict) -> None:
    STORE.write_text(json.dumps(store, indent=1, default=str, ensure_ascii=False) + "\n", encoding="utf-8")


def rewrite_pages(store: dict) -> list[Path]:
    """Rewrite every page's markers from the store; returns the pages that changed."""
    values = render_all(store)
    values[INDEX_KEY] = render_index(store)
    changed = []
    for path in doc_files():
        text = path.read_text(encoding="utf-8")
        new = rewrite_text(text, values)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


def run_section(sec: Section, note: str, store: dict) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=f"figures_{sec.name}_"))
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    r = Run(tmp)
    try:
        data = sec.run(r)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    store["sections"][sec.name] = {
        "kind": sec.kind,
        "at": _now(),
        "wall_s": time.perf_counter() - t0,
        "load": [load0, os.getloadavg()[0]],
        "machine": machine(note),
        "commands": r.commands,
        "data": data,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = list(SECTIONS)
    parser.add_argument(
        "--only", action="append", default=[], choices=names, metavar="SECTION", help="run only these"
    )
    parser.add_argument(
        "--skip", action="append", default=[], choices=names, metavar="SECTION", help="leave these out"
    )
    parser.add_argument("--note", default="", help="said next to every timing, e.g. 'shared by 4 developers'")
    parser.add_argument(
        "--rewrite-only", action="store_true", help="only rewrite the pages from figures.json"
    )
    parser.add_argument("--list", action="store_true", help="list the sections and their markers")
    parser.add_argument(
        "--keep-going", action="store_true", help="a failing section is reported, the rest run"
    )
    args = parser.parse_args()
    if args.list:
        for sec in SECTIONS.values():
            print(f"{sec.name:20s} {sec.kind:7s} {' '.join(sec.produces)} {' '.join(sec.images)}")
        return
    store = load_store()
    failed = []
    if not args.rewrite_only:
        chosen = [n for n in (args.only or names) if n not in args.skip]
        m = machine(args.note)
        print(
            f"figures on {m['host']} ({m['cpu']}, {m['cores']} "
            f"cores{', ' + args.note if args.note else ''}): {', '.join(chosen)}"
        )
        for name in chosen:
            t0 = time.perf_counter()
            try:
                run_section(SECTIONS[name], args.note, store)
            except Exception as exc:  # reported; with --keep-going the others still run
                if not args.keep_going:
                    raise
                failed.append(name)
                print(f"  {name}: FAILED: {exc}", flush=True)
                continue
            save_store(store)  # after every section: a crash keeps what was measured
            print(f"  {name}: {time.perf_counter() - t0:.0f} s (load {os.getloadavg()[0]:.1f})", flush=True)
    changed = rewrite_pages(store)
    print("rewrote " + (", ".join(str(p.relative_to(REPO)) for p in changed) or "nothing"))
    ran = [n for n in (args.only or names) if n not in args.skip and n not in failed]
    images = sorted({img for n in ran for img in SECTIONS[n].images})
    if images and not args.rewrite_only:
        print("look at: " + ", ".join(f"docs/img/{i}" for i in images))
    if failed:
        sys.exit(f"failed sections: {', '.join(failed)}")


if __name__ == "__main__":
    main()

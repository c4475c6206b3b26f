"""The human side of a robustness study: ``summary.txt``, ``robustness.png``, ``worst_plant.yaml``.

All three are built from the streamed ``samples.jsonl`` in one pass
(:func:`~thermo_casadi.robustness.stream.tally_samples`), never from the
records in memory.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..board.simconfig import SimConfig, plant_file_dict
from ..pcr.program import Program
from ..plotting import new_figure, save_figure
from ..safepath import inside, write_atomic
from ..serialize import write_json, write_yaml
from .batch import simulate_batch
from .controller import ControllerRecipe, build_from_recipe
from .stream import SAMPLES_NAME, Tally, tally_samples

#: Figures summarised by quantiles: key, label, unit.
FIGURES = (
    ("overshoot_c", "overshoot", "C"),
    ("hold_error_c", "hold error from {after:g} s after a step", "C"),
    ("hold_error_min_time_c", "hold error from minimum time + 1 s", "C"),
    ("settling_ratio", "settling time / minimum time", "x"),
    ("cycle_time_s", "cycle time", "s"),
)
QUANTILES = (0.05, 0.5, 0.95)
WORST_TRACES = 5
JSON_NAME = "robustness.json"
WORST_PLANT_NAME = "worst_plant.yaml"


def _celsius(value: Any) -> str:
    """A figure for a line of text: ``1.03 C`` (``none`` when the chip has none)."""
    return f"{value:.2f} C" if isinstance(value, (int, float)) and value == value else "none"


def write_worst_plant(out: Path, chip: SimConfig, record: dict[str, Any]) -> Path:
    """The worst chip as a plant file (with what it scored), replayable with ``run --plant``."""
    data = plant_file_dict(chip)
    data["description"] = (
        f"worst chip of a robustness batch (chip {record['index']}): overshoot "
        f"{_celsius(record['overshoot_c'])}, hold error {_celsius(record['hold_error_c'])}, "
        f"in spec: {record['in_spec']}"
    )
    return write_yaml(out / WORST_PLANT_NAME, data)


def describe_source(source: dict[str, Any]) -> str:
    """One line for where the chips came from (spread entries, or the fit and what was sampled)."""
    spreads = ", ".join(
        f"{s['parameter']} +-{100 * s['size']:g} %" if s["relative"] else f"{s['parameter']} +-{s['size']:g}"
        for s in source.get("spreads", [])
    )
    kinds = sorted({s["distribution"] for s in source.get("spreads", [])})
    if kinds:
        spreads += f" ({'/'.join(kinds)}; normal: 1 std)" if "normal" in kinds else f" ({kinds[0]})"
    if source.get("kind") == "identification":
        head = (
            f"model {source['model']} of {source['file']}, {', '.join(source['sampled'])} from its covariance"
        )
        return head + (f"; plus {spreads}" if spreads else "")
    return f"{source.get('base_plant')} ({source.get('file') or 'spread'}): {spreads or 'no spread'}"


def summary_text(payload: dict[str, Any], tally: Tally) -> str:
    """``summary.txt``: the batch, the quantiles of each figure, the fraction in spec, the worst chip.

    Parameters
    ----------
    payload
        The ``robustness.json`` content.
    tally
        The chips' figures (:func:`~thermo_casadi.robustness.stream.tally_samples`).

    Returns
    -------
    str
    """
    spec = payload["spec"]
    lines = [
        f"robustness of {payload['controller']['label']} on {payload['program']['name']}",
        f"batch: {describe_source(payload['source'])}",
        f"samples: {payload['samples_requested']} asked for, {payload['samples_run']} run, "
        f"{len(payload['rejected'])} draws rejected (not run) (seed {payload['seed']})"
        + ("" if payload["complete"] else "  [INCOMPLETE: interrupted]"),
        f"spec: overshoot <= {spec['max_overshoot_c']:g} C, |error| <= {spec['max_hold_error_c']:g} C "
        f"from {spec['hold_after_s']:g} s after each step, every transition settled",
        "",
        f"{'figure':44s} {'p5':>9s} {'median':>9s} {'p95':>9s} {'max':>9s}",
    ]
    for key, label, unit in FIGURES:
        v = tally.values[key]
        name = f"{label.format(after=spec['hold_after_s'])} ({unit})"
        if v.size == 0:
            lines.append(f"{name:44s} {'-':>9s}")
            continue
        q = [float(np.quantile(v, p)) for p in QUANTILES]
        lines.append(f"{name:44s} " + " ".join(f"{x:9.3f}" for x in (*q, float(v.max()))))
    n = payload["samples_run"]
    if n:
        ok = payload["in_spec"]
        lines += ["", f"in spec: {ok} of {n} chips = {100.0 * ok / n:.1f} %"]
        if tally.tripped:
            lines.append(f"tripped: {tally.tripped} chips (an interlock stopped the run)")
    if payload["rejected"]:
        reasons: dict[str, int] = {}
        for r in payload["rejected"]:
            key = r["reason"].split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
        lines.append("rejected draws: " + ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items())))
    worst = payload.get("worst")
    if worst:
        lines += [
            "",
            f"worst chip: {worst['index']} (overshoot {_celsius(worst['overshoot_c'])}, hold error "
            f"{_celsius(worst['hold_error_c'])}, in spec {worst['in_spec']}) -> {worst['plant_file']}",
        ]
    ex = payload["execution"]
    lines.append(
        f"ran: {ex['mode']}, {ex['workers']} worker(s), {ex['chunks']} chunks, {ex['wall_s']:.1f} s"
        + (f" ({ex['note']})" if ex["note"] else "")
    )
    return "\n".join(lines) + "\n"


def write_report(
    out: Path,
    payload: dict[str, Any],
    recipe: ControllerRecipe,
    program: Program,
    chip_of: Callable[[int], SimConfig],
    settings: Any,
    nominal: SimConfig | None,
    log: Callable[[str], None] = print,
) -> None:
    """Write ``worst_plant.yaml``, ``summary.txt`` and ``robustness.png`` from ``samples.jsonl``.

    Adds ``worst`` to ``payload`` and rewrites ``robustness.json``.

    Parameters
    ----------
    out
        The output folder (holds ``samples.jsonl``).
    payload
        The ``robustness.json`` content (gets a ``worst`` entry).
    recipe
        The controller (re-simulates the worst chips for their traces).
    program
        The program.
    chip_of
        Chip index -> its configuration (the worst chips are made again).
    settings
        The study's settings.
    nominal
        The nominal chip, drawn against the worst ones.
    log
        Where the summary is printed.
    """
    spec = settings.spec
    tally = tally_samples(inside(out, SAMPLES_NAME), spec, keep_worst=WORST_TRACES)
    ranked = tally.worst
    if ranked:
        worst = ranked[0]
        path = write_worst_plant(out, chip_of(worst["index"]), worst)
        payload["worst"] = {**{k: worst[k] for k in ("index", "overshoot_c", "hold_error_c", "in_spec")}}
        payload["worst"]["plant_file"] = str(path)
        write_json(inside(out, JSON_NAME), payload)
    text = summary_text(payload, tally)
    write_atomic(inside(out, "summary.txt"), text)
    log(text.rstrip())
    if settings.plots and ranked:
        shown = [chip_of(s["index"]) for s in ranked]
        labels = [f"chip {s['index']}" for s in ranked]
        if nominal is not None and nominal.kind == shown[0].kind:
            shown.append(nominal)
            labels.append("nominal")
        traces = simulate_batch(
            build_from_recipe(recipe),
            shown,
            program,
            params=recipe.params,
            final_hold_s=settings.final_hold_s,
            fan_policy=settings.fan_policy,
        )
        plot_study(out / "robustness.png", payload, tally, traces, labels)


def plot_study(path: Path, payload: dict[str, Any], tally: Tally, traces: Any, labels: list[str]) -> Path:
    """Histograms of the figures (spec limits marked) over the worst runs' traces against the nominal.

    Parameters
    ----------
    path
        The PNG to write.
    payload
        The ``robustness.json`` content.
    tally
        The chips' figures.
    traces
        A :class:`~thermo_casadi.robustness.batch.BatchResult` of the chips to draw.
    labels
        One label per chip of ``traces`` (``"nominal"`` is drawn in black).

    Returns
    -------
    Path
    """
    from matplotlib.ticker import MaxNLocator  # here: the study imports this module on the workers too

    fig, axes = new_figure(3, 2, width=11.0, height=10.0, sharex=False)
    spec = payload["spec"]
    limits = {"overshoot_c": spec["max_overshoot_c"], "hold_error_c": spec["max_hold_error_c"]}
    for ax, (key, label, unit) in zip(axes[:4], FIGURES[:4], strict=True):
        v = tally.values[key]
        if v.size:
            ax.hist(v, bins=40, color="tab:blue", alpha=0.8)
        if key in limits:
            ax.axvline(limits[key], color="tab:red", ls="--", label="spec")
            ax.legend(loc="upper right")
        ax.set_xlabel(f"{label.format(after=spec['hold_after_s'])} ({'°C' if unit == 'C' else unit})")
        ax.set_ylabel("chips")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # a count of chips: no 2.5 chips
    gs = axes[4].get_gridspec()
    for ax in axes[4:]:
        ax.remove()
    ax = fig.add_subplot(gs[2, :])
    ax.grid(True, alpha=0.3)
    for i, label in enumerate(labels):
        log = traces.log(i)
        nominal = label == "nominal"
        ax.plot(
            log["t_s"],
            log["temperature_c"] - log["target_c"],
            color="black" if nominal else None,
            lw=1.4 if nominal else 0.8,
            label=label,
            zorder=3 if nominal else 2,
        )
    hold = spec["max_hold_error_c"]
    ax.axhspan(-hold, hold, color="tab:green", alpha=0.15, label=f"±{hold:g} °C")
    ax.axhline(spec["max_overshoot_c"], color="tab:red", ls="--", lw=0.8, label="overshoot limit")
    ax.set_ylim(-1.5, 1.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("temperature - target (°C)")
    ax.legend(loc="lower right", ncol=5, fontsize=8)
    n = payload["samples_run"]
    frac = f"{100.0 * payload['in_spec'] / n:.1f} %" if n else "-"
    fig.suptitle(
        f"{payload['controller']['label']} on {payload['program']['name']}: {n:,} chips, {frac} in spec; "
        f"the {len(labels) - labels.count('nominal')} worst runs"
    )
    return save_figure(fig, path)

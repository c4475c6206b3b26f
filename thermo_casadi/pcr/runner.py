"""Run a PCR program on a board with a controller, and write the run folder.

The folder holds ``log.csv`` (one row per sample), ``events.jsonl``,
``run.yaml`` (program, plant, controller, gains, software version, start
time), ``metrics.json`` (computed from ``log.csv`` as written) and
``report.png``. They are written whatever ends the run — a trip or Ctrl-C
included — for the part that ran.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..channels import channels_of
from ..deprecation import renamed_fields
from ..interfaces import Controller
from ..model import HammersteinModel
from ..runtime.clock import Clock, MonotonicClock, SimulatedClock
from ..runtime.logger import CsvLog, EventLog
from ..runtime.loop import (
    BoardLike,
    ControlLoop,
    FanPolicy,
    LoopResult,
    Sample,
    log_columns,
)
from ..runtime.realtime import RealtimeSection
from ..runtime.safety import SafetyLimits, SafetyMonitor
from ..safepath import refuse_symlink
from ..serialize import write_json, write_yaml
from .limits_basis import LimitsBasis, model_basis
from .metrics import run_metrics
from .program import Program, program_to_dict
from .report import plot_run
from .runlog import control_samples, input_column, input_label, read_run_log
from .sequencer import ProgramSequencer, sequencer_preview


@renamed_fields({"v_max": "v_max_v"})
@dataclass(frozen=True)
class RunSettings:
    """How to run a program.

    Attributes
    ----------
    dt_s
        Sample time in s.
    v_max_v
        Heater limit in V (for the safety checks; ``v_max=`` is its deprecated spelling).
    realtime
        Real time on the monotonic clock, or lock-step as fast as possible.
    fan_policy
        ``always_on``, ``cooling`` or ``off``; recorded in ``run.yaml``.
    final_hold_s
        How long to keep a final ``hold_s: 0`` step; ``None``: until stopped.
    safety
        Host interlock thresholds.
    heater_resistance_ohm
        For the energy metric: ohms, or a function of the temperature array
        (the Pt film heats and senses); ``None`` if unknown.
    limits_model
        If given (and no ``limits_basis``), every transition's settling time is
        compared with the minimum time this model allows with ``0 <= v <= v_max``
        from the model's state at the change (replayed from the log).
    limits_basis
        What the minimum times are computed on (:mod:`.limits_basis`): the true
        plant on the simulated board, with the controller's preview.
    error_after_s
        When after a step the metrics take "the error after a step" (the board's
        channels say: 3 s on the chip, 2 min on a TCLab).
    plots
        Draw ``report.png`` (about a second of matplotlib per run); ``False``
        writes the log, events, ``run.yaml`` and ``metrics.json`` only.
    """

    dt_s: float = 0.055
    v_max_v: float = 3.5
    realtime: bool = False
    fan_policy: FanPolicy = "always_on"
    final_hold_s: float | None = 10.0
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    heater_resistance_ohm: float | Callable[[Any], Any] | None = None
    limits_model: HammersteinModel | None = None
    limits_basis: LimitsBasis | None = None
    error_after_s: float = 3.0
    plots: bool = True


@dataclass(frozen=True)
class RunResult:
    """Where a run's files are and how it ended."""

    out_dir: Path
    loop: LoopResult
    metrics: dict[str, Any]

    @property
    def status(self) -> str:
        """``completed``, ``stopped``, ``tripped`` or ``interrupted``."""
        return self.loop.status

    @property
    def ok(self) -> bool:
        """Whether the run ended as planned."""
        return self.loop.ok


def run_program(
    program: Program,
    board: BoardLike,
    controller: Controller,
    out_dir: str | Path,
    settings: RunSettings | None = None,
    *,
    metadata: Mapping[str, Any] | None = None,
    on_sample: Callable[[Sample], None] | None = None,
    sequencer: ProgramSequencer | None = None,
    clock: Clock | None = None,
    retries: Callable[[], int] | None = None,
    loop_hook: Callable[[ControlLoop], None] | None = None,
) -> RunResult:
    """Run ``program`` and write the run folder.

    Parameters
    ----------
    program
        A validated program.
    board, controller
        The board driver and a controller (:class:`~thermo_casadi.interfaces.Controller`);
        the controller is given the program's preview, and its ``run_stats()`` (if not
        ``None``) go into ``metrics["controller"]``.
    out_dir
        Folder for the run's files (created).
    settings
        Run settings (defaults: lock-step, 55 ms, fan always on).
    metadata
        Extra entries for ``run.yaml`` (plant, controller, gains, device ...).
    on_sample
        Called after every sample (progress bar, GUI buffer).
    sequencer
        A prepared sequencer (the GUI edits it live); default: one for ``program``.
    clock
        Override the clock (default: monotonic in real time, simulated otherwise).
    retries
        Returns the board's retry count so far (for the metrics).
    loop_hook
        Receives the loop before it starts (to keep a handle for stopping it).
    """
    settings = settings or RunSettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    events = EventLog(out / "events.jsonl")
    seq = sequencer or ProgramSequencer(program, final_hold_s=settings.final_hold_s)
    seq.attach_events(lambda kind, t, **f: events.log(kind, t, **f))
    controller.set_preview(sequencer_preview(seq, settings.dt_s))
    channels = channels_of(board, settings.v_max_v, settings.dt_s)
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    write_yaml(
        refuse_symlink(out / "run.yaml"),
        {
            "software": {"name": "thermo_casadi", "version": __version__},
            "started_utc": started,
            "program": program_to_dict(program),
            "settings": {
                "dt_s": settings.dt_s,
                "v_max_v": settings.v_max_v,
                "realtime": settings.realtime,
                "fan_policy": settings.fan_policy,
                "final_hold_s": settings.final_hold_s,
                "safety": settings.safety,
            },
            "channels": channels.to_dict(),
            **dict(metadata or {}),
        },
    )
    # real time: the loop thread gets what the machine allows (priority, locked memory, GC between samples)
    section = RealtimeSection() if settings.realtime and clock is None else None
    if clock is None:
        clock = MonotonicClock(idle=section.collect) if section else SimulatedClock()
    loop = ControlLoop(
        board,
        controller,
        SafetyMonitor(settings.safety, settings.v_max_v, settings.dt_s),
        clock,
        dt_s=settings.dt_s,
        realtime=settings.realtime,
        fan_policy=settings.fan_policy,
        retries=retries,
    )
    if loop_hook is not None:
        loop_hook(loop)
    # the fsync off the loop thread is one of the real-time measures (off in the benchmarks' baseline)
    columns = log_columns(loop.channels)
    log = CsvLog(out / "log.csv", columns, sync_in_background=bool(section and section.settings.priority))
    try:
        with section or contextlib.nullcontext():
            if section is not None:
                events.log("realtime", 0.0, **section.report)
            result = loop.run(seq, log, events, on_sample=on_sample)
        if section is not None:
            result.timing["realtime"] = section.report
    finally:
        log.close()
        events.close()
    metrics = write_run_outputs(
        out, program.name, result, settings, events.events, controller_stats=controller.run_stats()
    )
    return RunResult(out, result, metrics)


def write_run_outputs(
    out: Path,
    title: str,
    result: LoopResult,
    settings: RunSettings,
    events: list[dict[str, Any]],
    *,
    controller_stats: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Compute ``metrics.json`` from ``log.csv`` as written and draw ``report.png``.

    The plot is left out when ``settings.plots`` is ``False``.

    The metrics and the plot use the control samples (the trip and heater-off
    rows at the end left out, see :func:`~.runlog.control_samples`).

    Parameters
    ----------
    out
        The run folder.
    title
        Title of ``report.png``.
    result
        How the loop ended.
    settings
        The run's settings.
    events
        The event log's entries.
    controller_stats
        The controller's ``run_stats()`` (``metrics["controller"]``), if any.

    Returns
    -------
    dict
        The metrics as written; if a file could not be written (a full
        disk), ``not_written`` says which and why.
    """
    log = control_samples(read_run_log(out / "log.csv"))
    metrics = run_metrics(
        log,
        error_after_s=settings.error_after_s,
        heater_resistance_ohm=settings.heater_resistance_ohm,
        loop={
            "jitter_ms": result.timing.get("lateness_ms"),
            "overhead_us": result.timing.get("overhead_us"),
            "overruns": result.timing.get("overruns"),
            "retries": result.timing.get("retries"),
            "wall_s": result.timing.get("wall_s"),
        },
    )
    basis = settings.limits_basis
    if basis is None and settings.limits_model is not None:
        basis = model_basis(settings.limits_model, settings.v_max_v, settings.dt_s)
    if basis is not None:
        add_limit_ratios(metrics, basis, log)
    metrics["status"] = result.status
    column = input_column(log)
    name, unit = input_label(column)
    # what the input figures (heater_v2_s, report.png's lower panels) are in: V, or a TCLab's %
    metrics["input"] = {"column": column, "name": name, "unit": unit}
    metrics["trip"] = (
        {"reason": result.trip_reason, "detail": result.trip_detail} if result.trip_reason else None
    )
    metrics["hold_starts"] = [e for e in events if e["event"] == "hold_start"]
    if controller_stats is not None:
        metrics["controller"] = controller_stats
    try:
        write_json(refuse_symlink(out / "metrics.json"), metrics)
        if settings.plots and log["t_s"].size:
            suffix = "" if result.ok else f"  [{result.status}: {result.trip_reason or ''}]"
            plot_run(log, refuse_symlink(out / "report.png"), f"{title}{suffix}", metrics)
        elif not settings.plots:  # an earlier run's picture in a reused folder would describe another run
            (out / "report.png").unlink(missing_ok=True)
    except OSError as exc:  # a full disk: the metrics are still returned (and printed by `run`)
        metrics["not_written"] = f"{exc.filename or out}: {exc.strerror or exc}"
    return metrics


def first_action_sample(basis: LimitsBasis, k: int, n_samples: int) -> int:
    """The first sample whose heater input can answer a set-point change at sample ``k``.

    ``basis.lead_samples`` before it (the preview less the loop's delay): for a
    controller without preview one sample *after* the change -- over the
    change sample the heater still runs the command sent before the change
    was known (the replayed state includes it).
    """
    return min(max(0, k - basis.lead_samples), n_samples - 1)


def transition_limit_s(
    basis: LimitsBasis,
    states: np.ndarray,
    k: int,
    fan_on: bool,
    from_c: float,
    to_c: float,
    band_c: float,
    n_samples: int,
) -> float:
    """Minimum time (s, from the change at sample ``k``) of one transition of a run.

    Parameters
    ----------
    basis
        Plant, preview and loop delay.
    states
        The plant's state at every logged sample (``basis.states``).
    k
        Sample of the set-point change.
    fan_on
        Fan state then.
    from_c, to_c, band_c
        Old and new set point, settling band.
    n_samples
        Samples in the log.

    Raises
    ------
    ThermoCasadiError
        If the band cannot be reached within the search's 10 s.
    """
    from ..optimal.actual import minimum_time_from

    k0 = first_action_sample(basis, k, n_samples)
    plant = basis.plants[fan_on]
    lead = k - k0
    limit = minimum_time_from(
        plant, states[k0], from_c, to_c, band_c=band_c, preview=max(lead, 0), hold_tol_c=basis.hold_tol_c
    )
    return limit.time_s + max(-lead, 0) * plant.dt_s  # counted from the change


def add_limit_ratios(metrics: dict[str, Any], basis: LimitsBasis, log: Mapping[str, Any]) -> None:
    """Per transition: ``min_time_s`` (the physical limit) and ``time_ratio`` = settle / min.

    The limit is solved on ``basis`` from the plant's state when the
    controller could first act on the change (``basis.lead_samples`` before
    it: the preview less the loop's one-sample delay, so one sample *after*
    the change for a controller without preview) and with that preview
    (:func:`~thermo_casadi.optimal.actual.minimum_time_from`); the time is
    counted from the change.
    With the true plant known (simulated board), every transition also gets
    the noise-free figures ``true_overshoot_c`` and ``true_error_after_min_1s_c``
    (largest error from the minimum time + 1 s to the end of the hold). The
    warm-up and transitions smaller than the band get ``None``; the run gets
    worst / mean ratios and worst true figures over the program's transitions.

    Parameters
    ----------
    metrics
        The run's metrics (changed in place).
    basis
        Plant, state replay and preview (:mod:`.limits_basis`).
    log
        The run's log columns (``t_s``, ``temperature_c``, ``voltage_v``, ``fan``).
    """
    from ..errors import ThermoCasadiError

    band = metrics["run"]["band_c"]
    t = np.asarray(log["t_s"], dtype=float)
    states, true_c = basis.states(log)
    fan = np.asarray(log["fan"], dtype=float) > 0.5 if "fan" in log else np.ones(t.size, dtype=bool)
    ratios, true_err, true_over = [], [], []
    solved: dict[tuple, float | None] = {}
    segments = metrics["transitions"]
    for i, tr in enumerate(segments):
        tr["min_time_s"] = tr["time_ratio"] = None
        if tr["warmup"] or abs(tr["to_c"] - tr["from_c"]) <= band:
            continue
        k = int(np.searchsorted(t, tr["t_start_s"] - 1e-9))
        k0 = first_action_sample(basis, k, t.size)
        # PCR cycles meet nearly the same state again: one solve per state to 0.01 C
        key = (bool(fan[k]), tuple(np.round(states[k0], 2)), tr["from_c"], tr["to_c"], k - k0)
        if key not in solved:
            try:
                solved[key] = transition_limit_s(
                    basis, states, k, bool(fan[k]), tr["from_c"], tr["to_c"], band, t.size
                )
            except ThermoCasadiError:
                solved[key] = None
        t_min = solved[key]
        if t_min is None:
            continue
        tr["min_time_s"] = t_min
        tr["time_ratio"] = tr["settle_s"] / t_min if t_min and tr["settle_s"] is not None else None
        if tr["time_ratio"] is not None:
            ratios.append(tr["time_ratio"])
        if true_c is not None:
            end = (
                int(np.searchsorted(t, segments[i + 1]["t_start_s"] - 1e-9))
                if i + 1 < len(segments)
                else t.size
            )
            seg_t, seg_y = t[k:end] - t[k], true_c[k:end] - tr["to_c"]
            rising = tr["to_c"] > tr["from_c"]
            tr["true_overshoot_c"] = float(max(0.0, np.max(seg_y if rising else -seg_y)))
            late = seg_t >= t_min + 1.0 - 1e-9
            tr["true_error_after_min_1s_c"] = float(np.max(np.abs(seg_y[late]))) if late.any() else None
            true_over.append(tr["true_overshoot_c"])
            if tr["true_error_after_min_1s_c"] is not None:
                true_err.append(tr["true_error_after_min_1s_c"])
    run = metrics["run"]
    run["worst_time_ratio"] = max(ratios) if ratios else None
    run["mean_time_ratio"] = sum(ratios) / len(ratios) if ratios else None
    run["limits_model"] = basis.name
    run["limits_basis"] = {
        "kind": basis.kind,
        "name": basis.name,
        "preview_samples": basis.preview,
        "first_action_samples": -basis.lead_samples,
    }
    if true_c is not None:
        run["worst_true_overshoot_c"] = max(true_over) if true_over else None
        run["worst_true_error_after_min_1s_c"] = max(true_err) if true_err else None

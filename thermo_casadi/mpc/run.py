"""Run a PCR program with the MPC: wire the sequencer's preview in, record solve-time statistics.

:func:`~thermo_casadi.pcr.runner.run_program` builds its own sequencer
unless given one, and a given one does not log to the run's event file. So
this helper makes the sequencer, gives the controller its preview, buffers
the sequencer's events, and afterwards merges them into ``events.jsonl``,
recomputes ``metrics.json`` / ``report.png`` (so ``hold_starts`` are there)
and adds ``metrics["controller"]``: the MPC's solve-time statistics
(median / p99 / max in ms), backend, failures and band slack.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..pcr.program import Program
from ..pcr.runner import RunResult, RunSettings, run_program, write_run_outputs
from ..pcr.sequencer import ProgramSequencer
from ..runtime.loop import BoardLike
from ..serialize import to_plain, write_json
from .controller import MpcController, sequencer_preview


def run_mpc_program(
    program: Program,
    board: BoardLike,
    controller: MpcController,
    out_dir: str | Path,
    settings: RunSettings | None = None,
    *,
    metadata: dict[str, Any] | None = None,
) -> RunResult:
    """Run ``program`` with ``controller`` (given the program's preview) and write the run folder.

    Parameters
    ----------
    program
        A validated PCR program.
    board
        Board driver (real, simulated, or a model-backed test board).
    controller
        The MPC; its preview is replaced by this program's.
    out_dir
        Run folder.
    settings
        Run settings (default :class:`RunSettings`).
    metadata
        Extra ``run.yaml`` entries; the controller's description is added.

    Returns
    -------
    RunResult
        With ``metrics["controller"]`` holding the solve-time statistics.
    """
    settings = settings or RunSettings()
    buffered: list[dict[str, Any]] = []

    def on_event(kind: str, t_s: float, **fields: Any) -> None:
        buffered.append({"t_s": round(float(t_s), 6), "event": kind, **to_plain(fields)})

    seq = ProgramSequencer(program, final_hold_s=settings.final_hold_s, on_event=on_event)
    controller.set_preview(sequencer_preview(seq, settings.dt_s))
    meta = {"controller": controller.describe(), **dict(metadata or {})}
    result = run_program(program, board, controller, out_dir, settings, metadata=meta, sequencer=seq)
    out = Path(out_dir)
    events_path = out / "events.jsonl"
    events = [json.loads(line) for line in events_path.read_text(encoding="utf-8").splitlines() if line]
    events = sorted(events + buffered, key=lambda e: e["t_s"])  # stable: loop events first at equal times
    events_path.write_text("".join(json.dumps(e) + "\n" for e in events), encoding="utf-8")
    metrics = write_run_outputs(out, program.name, result.loop, settings, events)
    metrics["controller"] = controller.solve_stats()
    write_json(out / "metrics.json", metrics)
    return RunResult(result.out_dir, result.loop, metrics)

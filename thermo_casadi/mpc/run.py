"""Run a PCR program with the MPC on any board: wire the sequencer's preview in, record solve times.

:func:`run_mpc_program` makes the sequencer, gives the controller its
preview and adds ``metrics["controller"]`` (the MPC's solve-time statistics:
median / p99 / max in ms, backend, failures, band slack) after
:func:`~thermo_casadi.pcr.runner.run_program`. On a
:class:`~thermo_casadi.session.Session`, ``Session.run`` does the same for
any controller with a preview (``--law mpc``); :func:`run_mpc_session` is
kept as a shortcut.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..pcr.program import Program
from ..pcr.runner import RunResult, RunSettings, run_program
from ..pcr.sequencer import ProgramSequencer
from ..runtime.loop import BoardLike
from ..serialize import write_json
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
    _check_dt(controller, settings.dt_s)
    seq = ProgramSequencer(program, final_hold_s=settings.final_hold_s)
    controller.set_preview(sequencer_preview(seq, settings.dt_s))
    meta = {"controller": controller.describe(), **dict(metadata or {})}
    result = run_program(program, board, controller, out_dir, settings, metadata=meta, sequencer=seq)
    return record_solve_stats(result, controller)


def _check_dt(controller: MpcController, dt_s: float) -> None:
    """The MPC's model must be discretised at the loop's sample time."""
    if abs(controller.model.dt_s - dt_s) > 1e-12:
        raise ConfigError(
            f"MPC model {controller.model.name!r} has dt_s = {controller.model.dt_s}, but the loop runs at "
            f"{dt_s} s: build the controller with model.replace(dt_s={dt_s})"
        )


def record_solve_stats(result: RunResult, controller: MpcController) -> RunResult:
    """Add the controller's solve-time statistics to ``metrics.json`` and the result."""
    metrics = {**result.metrics, "controller": controller.solve_stats()}
    write_json(Path(result.out_dir) / "metrics.json", metrics)
    return RunResult(result.out_dir, result.loop, metrics)


def run_mpc_session(
    session: Any,
    program: Program,
    controller: MpcController,
    out_dir: str | Path,
    **options: Any,
) -> RunResult:
    """Run ``program`` on a :class:`~thermo_casadi.session.Session`'s board with the MPC.

    Parameters
    ----------
    session
        An open session.
    program
        The PCR program.
    controller
        The MPC (its model at the session's sample time).
    out_dir
        Run folder.
    **options
        Passed to ``Session.run`` (``final_hold_s``, ``fan_policy``, ``safety`` ...), which
        wires the preview and records the solve-time statistics.

    Returns
    -------
    RunResult
    """
    from ..runtime.prepare import PreparedController

    _check_dt(controller, session.dt_s)
    prepared = PreparedController(controller, controller.describe())  # type: ignore[arg-type]
    return session.run(program, prepared, out_dir=out_dir, **options)

"""Run a PCR program with the MPC on any board (a shortcut over ``run_program``).

:func:`~thermo_casadi.pcr.runner.run_program` already gives any
:class:`~thermo_casadi.interfaces.Controller` the program's preview and
records its ``run_stats()`` (the MPC's solve times: median / p99 / max in ms,
backend, failures, band slack) in ``metrics["controller"]``. This module adds
what is particular to the MPC: its model must be discretised at the loop's
sample time, and its description goes into ``run.yaml``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..mpc.controller import MpcController
from ..runtime.loop import BoardLike
from ..runtime.prepare import PreparedController
from .program import Program
from .runner import RunResult, RunSettings, run_program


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
    check_dt(controller, settings.dt_s)
    meta = {"controller": controller.describe(), **dict(metadata or {})}
    return run_program(program, board, controller, out_dir, settings, metadata=meta)


def check_dt(controller: MpcController, dt_s: float) -> None:
    """The MPC's model must be discretised at the loop's sample time.

    Raises
    ------
    ConfigError
        When it is not, saying how to rebuild it.
    """
    if abs(controller.model.dt_s - dt_s) > 1e-12:
        raise ConfigError(
            f"MPC model {controller.model.name!r} has dt_s = {controller.model.dt_s}, but the loop runs at "
            f"{dt_s} s: build the controller with model.replace(dt_s={dt_s})"
        )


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
        Passed to ``Session.run`` (``final_hold_s``, ``fan_policy``, ``safety`` ...).

    Returns
    -------
    RunResult
    """
    check_dt(controller, session.dt_s)
    prepared = PreparedController(controller, controller.describe())
    return session.run(program, prepared, out_dir=out_dir, **options)

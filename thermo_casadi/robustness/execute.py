"""Running a batch in chunks: in this process, or on ``dask.distributed`` (a LocalCluster or a scheduler).

The chips are cut into chunks; each chunk is one :func:`run_chunk` call
(simulate the chunk's chips together, compute each chip's figures). With
Dask the chunks go to the workers and their results stream back as they
finish (``as_completed``); ``on_chunk`` is called for each one, so the
caller can show progress and keep a partial ``robustness.json`` on disk.
Results do not depend on where or in which order chunks ran: every chip
carries its own parameters and noise seed.

Dask is optional (the ``robustness`` extra). Without it, or with
``workers=1`` and no scheduler, everything runs here, and :attr:`Execution.mode`
says so.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..board.simconfig import plant_file_dict, sim_config_from_reader
from ..config import ConfigReader
from ..errors import ConfigError
from ..pcr.program import Program, program_from_dict, program_to_dict
from .batch import FIGURE_COLUMNS, simulate_batch
from .controller import ControllerRecipe, build_from_recipe
from .evaluate import Spec, chip_figures

#: Environment variable naming a Dask scheduler (as ``--scheduler``).
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: a few chips, and everything needed to run them anywhere (picklable).

    Attributes
    ----------
    recipe
        The controller.
    program
        The program as its mapping.
    chips
        ``(index, plant file mapping)`` per chip.
    spec
        The spec chips are judged against.
    min_times
        ``[(from_c, to_c, seconds)]``: the minimum times on the controller's model.
    final_hold_s
        Length of a final ``hold_s: 0`` step.
    fan_policy
        The loop's fan policy.
    band_c
        Settling band in C.
    """

    recipe: ControllerRecipe
    program: dict[str, Any]
    chips: tuple[tuple[int, dict[str, Any]], ...]
    spec: Spec
    min_times: tuple[tuple[float, float, float], ...]
    final_hold_s: float = 10.0
    fan_policy: str = "always_on"
    band_c: float = 0.5


def run_chunk(task: ChunkTask) -> list[dict[str, Any]]:
    """Simulate one chunk's chips together; one record ``{index, **figures}`` per chip."""
    controller = build_from_recipe(task.recipe)
    program = program_from_dict(task.program)
    configs = [sim_config_from_reader(ConfigReader(chip, prefix=f"chip {i}")) for i, chip in task.chips]
    result = simulate_batch(
        controller,
        configs,
        program,
        params=task.recipe.params,
        final_hold_s=task.final_hold_s,
        fan_policy=task.fan_policy,
        columns=FIGURE_COLUMNS,  # the figures' columns only: the loop writes a third of the log
    )
    min_times = {(a, b): t for a, b, t in task.min_times}
    records = []
    for j, (index, _) in enumerate(task.chips):
        figures = chip_figures(result.log(j), result.status[j], task.spec, min_times, task.band_c)
        figures["trip"] = result.trip_reason[j]
        records.append({"index": index, **figures})
    return records


def make_tasks(
    recipe: ControllerRecipe,
    program: Program,
    chips: Sequence[tuple[int, Any]],
    spec: Spec,
    min_times: dict[tuple[float, float], float],
    *,
    chunk_size: int,
    final_hold_s: float = 10.0,
    fan_policy: str = "always_on",
    band_c: float = 0.5,
) -> list[ChunkTask]:
    """Cut ``chips`` into tasks of ``chunk_size`` chips.

    Parameters
    ----------
    recipe
        The controller.
    program
        The program.
    chips
        ``(index, SimConfig)`` per chip.
    spec
        The spec.
    min_times
        ``{(from_c, to_c): seconds}``.
    chunk_size
        Chips per task.
    final_hold_s, fan_policy, band_c
        As in :class:`ChunkTask`.

    Returns
    -------
    list of ChunkTask
    """
    if chunk_size < 1:
        raise ConfigError(f"chunk size = {chunk_size!r}: expected an integer >= 1")
    program_dict = program_to_dict(program)
    times = tuple((a, b, t) for (a, b), t in sorted(min_times.items()))
    return [
        ChunkTask(
            recipe,
            program_dict,
            tuple((i, plant_file_dict(c)) for i, c in chips[k : k + chunk_size]),
            spec,
            times,
            final_hold_s,
            fan_policy,
            band_c,
        )
        for k in range(0, len(chips), chunk_size)
    ]


@dataclass
class Execution:
    """Where and how a batch ran (recorded in ``robustness.json``).

    Attributes
    ----------
    mode
        ``dask`` or ``single-process``.
    scheduler
        The scheduler's address (Dask), else ``None``.
    workers
        Worker processes used.
    chunks
        Number of chunks.
    note
        Why it ran single-process, if it did.
    wall_s
        Wall time of the whole batch.
    """

    mode: str
    scheduler: str | None = None
    workers: int = 1
    chunks: int = 0
    note: str = ""
    wall_s: float = 0.0
    chunk_wall_s: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "mode": self.mode,
            "scheduler": self.scheduler,
            "workers": self.workers,
            "chunks": self.chunks,
            "note": self.note,
            "wall_s": self.wall_s,
        }


def default_chunk_size(n_chips: int, workers: int) -> int:
    """Two chunks per worker (streaming, some balance), at most 500 chips per chunk.

    A sample of a batch costs a fixed ~100 numpy calls however many chips it
    holds, so big chunks are cheaper per chip.
    """
    return max(1, min(500, math.ceil(n_chips / max(1, 2 * workers))))


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return False
    return True


#: The address schemes dask.distributed connects with (``tcp://HOST:8786``, ``tls://...``).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")
#: How long a scheduler may take to accept a connection before the study is refused.
CONNECT_TIMEOUT_S = 3.0


def check_scheduler(address: str, where: str = "--scheduler", timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse a scheduler address that is malformed or where nothing accepts a connection.

    Dask itself waits 10 s and then raises a chain of tracebacks; this tries
    one TCP connection (``timeout_s``) first and says in one line what is wrong.

    Parameters
    ----------
    address
        ``tcp://HOST:PORT`` (``HOST:PORT`` is taken as tcp), ``tls://...``.
    where
        Where it came from, for the message (``--scheduler``, ``$DASK_SCHEDULER_ADDRESS``).
    timeout_s
        Connection timeout.

    Raises
    ------
    ConfigError
        A malformed address, or no answer at ``HOST:PORT``.
    """
    import socket
    import urllib.parse

    expected = "an address like tcp://HOST:8786"
    parts = urllib.parse.urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        port = parts.port
    except ValueError:
        port = None
    scheme = parts.scheme.lower()
    if scheme not in SCHEDULER_SCHEMES or not parts.hostname or any(c.isspace() for c in address):
        raise ConfigError(f"{where} = {address!r}: expected {expected}")
    if scheme in ("inproc", "ucx"):
        return
    if port is None:
        raise ConfigError(f"{where} = {address!r}: no port; expected {expected}")
    try:
        socket.create_connection((parts.hostname, port), timeout=timeout_s).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__.replace("Error", "").lower() or "no answer"
        raise ConfigError(
            f"{where} = {address!r}: no Dask scheduler answers at {parts.hostname}:{port} ({reason}, "
            f"{timeout_s:g} s); start one there, or leave --scheduler out for a LocalCluster"
        ) from None


def plan_execution(scheduler: str | None, workers: int | None) -> Execution:
    """Choose where to run: an explicit or ``$DASK_SCHEDULER_ADDRESS`` scheduler, a LocalCluster, or here."""
    explicit = bool(scheduler)
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers = {workers!r}: expected an integer >= 1")
    if not dask_available():
        if scheduler:
            raise ConfigError(
                f"--scheduler {scheduler}: dask.distributed is not installed "
                "(pip install 'thermo-casadi[robustness]')"
            )
        return Execution(
            "single-process", note="dask.distributed not installed (pip install 'thermo-casadi[robustness]')"
        )
    if scheduler:
        check_scheduler(scheduler, "--scheduler" if explicit else f"${SCHEDULER_ENV}")
        return Execution("dask", scheduler=scheduler, workers=workers or 0)
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n == 1:
        return Execution("single-process", note="one worker asked for")
    return Execution("dask", workers=n)


def run_tasks(
    tasks: Sequence[ChunkTask],
    execution: Execution,
    on_chunk: Callable[[list[dict[str, Any]]], None],
) -> Execution:
    """Run every task where ``execution`` says, calling ``on_chunk`` with each chunk's records as it ends.

    A ``KeyboardInterrupt`` propagates after the cluster is shut down; the
    chunks already passed to ``on_chunk`` are the caller's to keep.
    """
    execution.chunks = len(tasks)
    start = time.perf_counter()
    try:
        if execution.mode == "single-process":
            for task in tasks:
                t0 = time.perf_counter()
                on_chunk(run_chunk(task))
                execution.chunk_wall_s.append(time.perf_counter() - t0)
        else:
            _run_on_dask(tasks, execution, on_chunk)
    finally:
        execution.wall_s = time.perf_counter() - start
    return execution


def _run_on_dask(
    tasks: Sequence[ChunkTask], execution: Execution, on_chunk: Callable[[list[dict[str, Any]]], None]
) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if execution.scheduler:
        try:
            client = Client(execution.scheduler, timeout="10s")
        except Exception as exc:  # whatever answered there is not a scheduler we can use
            first = (str(exc).splitlines() or [""])[0][:120]
            raise ConfigError(
                f"--scheduler = {execution.scheduler!r}: not a Dask scheduler we can use "
                f"({type(exc).__name__}: {first})"
            ) from None
    else:
        _build_loop_here(tasks)
        cluster = LocalCluster(
            n_workers=execution.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=40,
        )
        client = Client(cluster)
        execution.scheduler = cluster.scheduler_address
    try:
        if not execution.workers:
            execution.workers = len(client.scheduler_info().get("workers", {}))
        futures = client.map(run_chunk, list(tasks), pure=False)
        for future in as_completed(futures):
            on_chunk(future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _build_loop_here(tasks: Sequence[ChunkTask]) -> None:
    """Build the compiled batch loop before a LocalCluster starts: its workers share this user's cache.

    Otherwise every worker would compile the same library at once on its
    first chunk; now each only loads it. Without a compiler nothing is built
    (the workers fall back to the numpy loop and warn).
    """
    from .compiled import BatchBuildError, batch_library

    if tasks:
        with contextlib.suppress(BatchBuildError):
            batch_library(build_from_recipe(tasks[0].recipe))

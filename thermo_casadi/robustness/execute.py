"""Running a batch in chunks: in this process, or on ``dask.distributed`` (a LocalCluster or a scheduler).

The chips are cut into chunks; each chunk is one :func:`~.chunk.run_chunk` call
(make the chunk's chips from their draws, simulate them together, compute
each chip's figures, encode their ``samples.jsonl`` lines). Chunk sizes are
chosen so a chunk takes about :data:`CHUNK_TARGET_S` (:class:`ChunkPlanner`:
a small pilot chunk per worker first, then sizes from the per-chip cost
measured on the chunks that came back). With Dask the chunks go to the
workers pickled as bytes (:mod:`.remote`: the scheduler passes them on
unread), a bounded number in flight, and their results are handed to
``on_chunk`` in chunk order (so the streamed file is the same wherever the
chips ran, and memory is bounded by the window, not the batch). The
compiled loop is built once on the client and shipped to the workers as
bytes (:mod:`.ship`); the workers run with BLAS / OpenMP pinned to one
thread (:data:`THREAD_ENV`, set by the nanny before the worker process
imports numpy). Results do not depend on where or in which chunk a chip
ran: every chip carries its own parameters and noise seed.

Dask is optional (the ``robustness`` extra). Without it, or with
``workers=1`` and no scheduler, everything runs here, and :attr:`Execution.mode`
says so.
"""

from __future__ import annotations

import math
import os
import pickle
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from ..board.simconfig import plant_file_dict
from ..errors import ConfigError
from ..pcr.program import Program, program_to_dict
from .chunk import ChunkResult, ChunkTask, run_chunk
from .controller import ControllerRecipe, build_from_recipe
from .evaluate import Spec
from .remote import submit_args
from .ship import LibraryShipment, pack_library
from .spread import chip_parameters

#: Environment variable naming a Dask scheduler (as ``--scheduler``).
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
#: Seconds one chunk should take on a worker.
CHUNK_TARGET_S = 1.0
#: Chips in the pilot chunks, before any per-chip cost is known.
PILOT_CHIPS = 16
#: Most chips in a chunk (bounds a chunk's logs in memory: ~1.4 MB per 100 chips of Fig. 10).
MAX_CHUNK = 2000
#: BLAS / OpenMP thread pools pinned to one per worker (one worker process per core). A
#: ``dask worker``'s nanny sets the same by default (``distributed.nanny.pre-spawn-environ``).
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

#: Dask settings of the cluster's processes (a LocalCluster's scheduler, nannies and workers; a shell
#: ``dask scheduler`` / ``dask worker`` takes them from the environment, :data:`CLUSTER_CONFIG_ENV`,
#: docs/robustness.md). No statistical profiler: its history (a call tree a second, 1,000 kept) grows a
#: worker by ~100 MB over a long study. The event-loop watchdog, the resource sampler (for a dashboard
#: we do not run) and the memory monitor at 1 s, 5 s and 1 s instead of 20 ms, 500 ms and 100 ms:
#: measured idle, they cost each worker ~12 ms of CPU a second and the client (a LocalCluster's
#: scheduler and nannies) ~23 ms, which on a machine whose cores all run workers come out of the chunks.
CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def config_env(config: dict[str, Any]) -> dict[str, str]:
    """Dask settings as the environment variables Dask reads them from (``DASK_A__B__C=value``)."""
    return {"DASK_" + k.upper().replace(".", "__").replace("-", "_"): str(v) for k, v in config.items()}


#: :data:`CLUSTER_CONFIG` as environment variables for ``dask scheduler`` and ``dask worker``.
CLUSTER_CONFIG_ENV = config_env(CLUSTER_CONFIG)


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
            tuple((i, plant_file_dict(c), chip_parameters(c)) for i, c in chips[k : k + chunk_size]),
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
    chunk_wall_s
        Each chunk's time on its worker.
    per_chip_s
        The measured cost of one chip on a worker (what chunk sizes were chosen from).
    threads
        The workers' BLAS / OpenMP thread settings as seen in the workers.
    shipped
        Whether the compiled loop was sent to the workers as bytes.
    """

    mode: str
    scheduler: str | None = None
    workers: int = 1
    chunks: int = 0
    note: str = ""
    wall_s: float = 0.0
    chunk_wall_s: list[float] = field(default_factory=list)
    per_chip_s: float | None = None
    threads: str = ""
    shipped: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "mode": self.mode,
            "scheduler": self.scheduler,
            "workers": self.workers,
            "chunks": self.chunks,
            "note": self.note,
            "wall_s": self.wall_s,
            "per_chip_s": self.per_chip_s,
            "threads": self.threads,
            "shipped": self.shipped,
        }


class ChunkPlanner:
    """Chunk boundaries over ``total`` draws: ~``target_s`` per chunk from the per-chip cost measured so far.

    Until a chunk has come back, chunks have ``pilot`` chips; then
    ``target_s / cost per chip`` (at most :data:`MAX_CHUNK`, and at most an
    even share of what is left per worker, so the last chunks end together,
    but not below ``pilot`` chips while that many are left: a tail of 1-chip
    chunks is a round trip each). The cost is the mean over the chunks larger
    than a pilot once one is back: a worker's first chunk also loads the
    compiled loop, which on 16 chips doubles their cost and would halve the
    next chunks. A ``fixed`` size overrides all of it (``--chunk-size``).

    Parameters
    ----------
    total
        Draws to cut.
    workers
        Workers sharing them.
    fixed
        Chips per chunk, if given.
    target_s
        Seconds a chunk should take.
    pilot
        Chips per chunk before any cost is known.
    """

    def __init__(
        self,
        total: int,
        workers: int = 1,
        fixed: int | None = None,
        target_s: float = CHUNK_TARGET_S,
        pilot: int = PILOT_CHIPS,
    ) -> None:
        if fixed is not None and fixed < 1:
            raise ConfigError(f"chunk size = {fixed!r}: expected an integer >= 1")
        self.total, self.workers, self.fixed = total, max(1, workers), fixed
        self.target_s, self.pilot = target_s, pilot
        self.position = 0
        self._chips = [0, 0]  # chunks of at most `pilot` chips, larger chunks
        self._seconds = [0.0, 0.0]

    def restart(self, total: int) -> None:
        """Cut a new range of ``total`` draws, keeping the measured cost."""
        self.total, self.position = total, 0

    @property
    def per_chip_s(self) -> float | None:
        """Mean measured seconds per draw (of the chunks larger than a pilot, if any), ``None`` before any."""
        k = 1 if self._chips[1] else 0
        return self._seconds[k] / self._chips[k] if self._chips[k] else None

    def observe(self, draws: int, seconds: float) -> None:
        """A chunk of ``draws`` took ``seconds`` on its worker."""
        k = 1 if draws > self.pilot else 0
        self._chips[k] += draws
        self._seconds[k] += seconds

    def next(self) -> tuple[int, int] | None:
        """The next chunk ``(start, end)``, or ``None`` when every draw is in a chunk."""
        remaining = self.total - self.position
        if remaining <= 0:
            return None
        if self.fixed is not None:
            size = self.fixed
        else:
            cost = self.per_chip_s
            size = self.pilot if cost is None else round(self.target_s / max(cost, 1e-9))
            size = max(1, min(size, MAX_CHUNK))
            size = max(min(size, math.ceil(remaining / self.workers)), min(size, self.pilot))
        start = self.position
        self.position = min(self.total, start + size)
        return start, self.position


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


class Runner:
    """Runs chunks where an :class:`Execution` says; made by :func:`open_runner`.

    Attributes
    ----------
    prepared
        What :func:`open_runner`'s ``prepare`` returned (``None`` without one).
    """

    def __init__(
        self, execution: Execution, client: Any = None, shipment: Any = None, prepared: Any = None
    ) -> None:
        self.execution = execution
        self.client = client
        self.shipment = shipment
        self.prepared = prepared

    def run(
        self,
        planner: ChunkPlanner,
        make_task: Callable[[int, int], ChunkTask],
        on_chunk: Callable[[ChunkResult], None],
    ) -> None:
        """Run chunks until ``planner`` has none left; ``on_chunk`` gets each result in chunk order.

        Parameters
        ----------
        planner
            Gives chunk boundaries, learns from the chunks' times.
        make_task
            ``(start, end)`` -> the chunk's task.
        on_chunk
            Called with each chunk's result, in chunk order.
        """
        ex = self.execution
        if self.client is None:
            while (span := planner.next()) is not None:
                result = run_chunk(make_task(*span))
                self._done(planner, result)
                on_chunk(result)
            return
        from dask.distributed import as_completed

        workers = max(1, ex.workers)
        window = 3 * workers  # chunks in flight or waiting for their turn: bounds memory
        order: dict[Any, int] = {}
        ready: dict[int, ChunkResult] = {}
        stream = as_completed()
        submitted = delivered = 0

        def fill() -> None:
            nonlocal submitted
            # one pilot chunk per worker until a cost is known, then the window of sized chunks
            known = planner.fixed is not None or planner.per_chip_s is not None
            while len(order) + len(ready) < (window if known else workers) and (span := planner.next()):
                function, task = submit_args(make_task(*span))
                future = self.client.submit(function, task, self.shipment, pure=False)
                order[future] = submitted
                submitted += 1
                stream.add(future)

        fill()
        for future in stream:
            result = pickle.loads(future.result())
            ready[order.pop(future)] = result
            self._done(planner, result)
            while delivered in ready:
                on_chunk(ready.pop(delivered))
                delivered += 1
            fill()

    def _done(self, planner: ChunkPlanner, result: ChunkResult) -> None:
        planner.observe(result.draws, result.compute_s)
        self.execution.chunks += 1
        self.execution.chunk_wall_s.append(result.compute_s)
        self.execution.per_chip_s = planner.per_chip_s


@contextmanager
def open_runner(
    execution: Execution, recipe: ControllerRecipe, prepare: Callable[[], Any] | None = None
) -> Iterator[Runner]:
    """A :class:`Runner` for ``execution``; on Dask, the cluster (started or joined) is closed on exit.

    On Dask the compiled loop is built here once and sent to every worker as
    bytes (:mod:`.ship`); the workers' thread settings are read back into
    :attr:`Execution.threads`. ``prepare`` (the caller's own set-up) and the
    loop's build run in one thread while the cluster starts or is joined,
    which is mostly waiting for processes. A ``KeyboardInterrupt`` propagates
    after the cluster is shut down.

    Parameters
    ----------
    execution
        Where to run (updated: scheduler address, workers, wall time).
    recipe
        The controller (whose loop is built and shipped).
    prepare
        Called once before the first chunk; its result is :attr:`Runner.prepared`.
    """
    start = time.perf_counter()
    try:
        if execution.mode == "single-process":
            yield Runner(execution, prepared=prepare() if prepare is not None else None)
            return
        with _dask_client(execution, recipe, prepare) as (client, shipment, prepared):
            yield Runner(execution, client, shipment, prepared)
    finally:
        execution.wall_s = time.perf_counter() - start


@contextmanager
def _dask_client(
    execution: Execution, recipe: ControllerRecipe, prepare: Callable[[], Any] | None
) -> Iterator[tuple[Any, Any, Any]]:
    from concurrent.futures import ThreadPoolExecutor

    def set_up() -> tuple[Any, LibraryShipment | None]:
        # one thread for all the CasADi work (CasADi is not used from two threads at once)
        return (prepare() if prepare is not None else None), pack_library(build_from_recipe(recipe))

    with ThreadPoolExecutor(1, thread_name_prefix="thermo_casadi_set_up") as pool:
        pending = pool.submit(set_up)
        with _connect(execution) as client:
            if not execution.workers:
                execution.workers = len(client.scheduler_info().get("workers", {}))
            execution.threads = _thread_settings(client.run(_worker_threads))
            prepared, shipment = pending.result()
            future = None
            if shipment is not None:
                future = client.scatter(shipment, broadcast=True)
                execution.shipped = True
            yield client, future, prepared


@contextmanager
def _connect(execution: Execution) -> Iterator[Any]:
    """A client of the scheduler ``execution`` names, or of a LocalCluster started here; closed on exit."""
    import dask
    from dask.distributed import Client, LocalCluster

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
        # read by the scheduler and the nannies as they start; the workers get it from their nanny
        with dask.config.set(CLUSTER_CONFIG):
            cluster = LocalCluster(
                n_workers=execution.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
                env=THREAD_ENV,  # set by the nanny before the worker process imports numpy
            )
        client = Client(cluster)
        execution.scheduler = cluster.scheduler_address
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _worker_threads() -> dict[str, str | None]:
    """The thread settings a worker process runs with (called on the workers)."""
    return {k: os.environ.get(k) for k in THREAD_ENV}


def _thread_settings(per_worker: dict[str, dict[str, str | None]]) -> str:
    """One line for the workers' thread settings: pinned to 1 everywhere, or which worker is not."""
    unpinned = sorted(
        w for w, env in per_worker.items() if any(env.get(k) != v for k, v in THREAD_ENV.items())
    )
    if not unpinned:
        return f"pinned to 1 in {len(per_worker)} workers ({', '.join(THREAD_ENV)})"
    return f"NOT pinned in {len(unpinned)} of {len(per_worker)} workers (set {', '.join(THREAD_ENV)}=1)"


def _build_loop_here(tasks: Sequence[ChunkTask]) -> LibraryShipment | None:
    """Build the compiled batch loop here (this user's cache) for ``tasks``' controller; its shipment."""
    return pack_library(build_from_recipe(tasks[0].recipe)) if tasks else None

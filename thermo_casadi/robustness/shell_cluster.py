"""A real Dask cluster on this machine: ``dask scheduler`` and ``dask worker`` processes, as from a shell.

What ``docs/robustness.md`` tells a user to type, started as subprocesses
(``python -m dask scheduler`` / ``python -m dask worker``, the same command
line tools) on free localhost ports, so the benchmark and the tests run a
study through ``--scheduler`` against separate processes, not a
LocalCluster. Every process is started in its own session and killed (its
whole process group) when the context ends, however it ends.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from ..errors import ThermoCasadiError
from ..safepath import open_new_for_writing
from .execute import CLUSTER_CONFIG_ENV

#: Seconds to wait for the scheduler to listen and the workers to register.
START_TIMEOUT_S = 90.0


class ClusterStartError(ThermoCasadiError):
    """The scheduler or a worker did not come up in time (its last output is in the message)."""


def free_port() -> int:
    """A TCP port nothing listens on now (localhost)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def shell_cluster(
    workers: int,
    folder: str | Path,
    worker_env: Mapping[str, str] | None = None,
    timeout_s: float = START_TIMEOUT_S,
) -> Iterator[str]:
    """Start a scheduler and ``workers`` one-thread workers; yields the scheduler's ``tcp://`` address.

    Parameters
    ----------
    workers
        Worker processes (one ``dask worker --nworkers N --nthreads 1`` command).
    folder
        Where the processes keep their logs and scratch space.
    worker_env
        Environment of the workers (default: this process's); the scheduler and the workers get
        the docs' Dask settings on top (:data:`~thermo_casadi.robustness.execute.CLUSTER_CONFIG_ENV`).
    timeout_s
        How long the cluster may take to come up.

    Raises
    ------
    ClusterStartError
        Something did not start in ``timeout_s``.
    """
    from dask.distributed import Client

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    address = f"tcp://127.0.0.1:{free_port()}"
    procs: list[tuple[subprocess.Popen, Path]] = []

    def start(args: list[str], name: str, env: Mapping[str, str] | None) -> None:
        log = folder / f"{name}.log"
        with open_new_for_writing(log, "wb") as fh:  # the child keeps its own copy of the descriptor
            proc = subprocess.Popen(
                [sys.executable, "-m", "dask", *args],
                stdout=fh,
                stderr=subprocess.STDOUT,
                env=dict(env) if env is not None else None,
                start_new_session=True,  # its own process group: killed whole at the end
            )
        procs.append((proc, log))

    try:
        start(
            ["scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"],
            "scheduler",
            {**os.environ, **CLUSTER_CONFIG_ENV},
        )
        # the workers start beside the scheduler (they retry until it listens), as one `dask worker`
        # command the way the docs start them: one process whose nannies each spawn a worker
        start(
            [
                "worker",
                address,
                "--nworkers",
                str(workers),
                "--nthreads",
                "1",
                "--no-dashboard",
                "--local-directory",
                str(folder / "workers"),
            ],
            "workers",
            {**(os.environ if worker_env is None else worker_env), **CLUSTER_CONFIG_ENV},
        )
        _wait_listening(address, timeout_s, procs)
        with Client(address, timeout=f"{timeout_s}s") as client:
            try:
                client.wait_for_workers(workers, timeout=timeout_s)
            except TimeoutError:
                raise ClusterStartError(f"{workers} dask workers did not register: {_tails(procs)}") from None
        yield address
    finally:
        _kill([proc for proc, _ in procs])


def _wait_listening(address: str, timeout_s: float, procs: list) -> None:
    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            socket.create_connection((host, int(port)), timeout=1.0).close()
            return
        except OSError:
            if procs[0][0].poll() is not None:
                break
            time.sleep(0.05)
    raise ClusterStartError(f"dask scheduler at {address} did not start: {_tails(procs)}")


def _tails(procs: list) -> str:
    parts = []
    for proc, log in procs:
        text = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        parts.append(f"{log.name} (exit {proc.poll()}): {text[-1][:160] if text else '(no output)'}")
    return "; ".join(parts)


def _kill(procs: list[subprocess.Popen]) -> None:
    """Stop every process group: SIGTERM to all at once, up to 10 s to finish, then SIGKILL to what is left.

    All at once, not one after the other: a worker takes ~0.2 s to close, and the
    scheduler then only sees its workers leave.
    """
    for proc in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
    end = time.monotonic() + 10.0
    for proc in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=max(0.0, end - time.monotonic()))
    for proc in procs:
        with contextlib.suppress(ProcessLookupError):  # a nanny's worker process may outlive it
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)

"""What a Dask task calls: a chunk pickled on the client, unpickled only on the worker that runs it.

``dask.distributed``'s scheduler unpickles every task it is sent (to read its
dependencies), and with it everything the task's arguments refer to: a
:class:`~thermo_casadi.robustness.chunk.ChunkTask` would make a ``dask
scheduler`` import thermo_casadi, numpy and CasADi at the first chunk (the
first chunk came back 0.7 s later than on a LocalCluster, measured at 20,000
chips) and need them installed. A task made by
:func:`submit_args` holds only this module's function and bytes, and this
module imports nothing heavy, so the scheduler passes chunks on unread.
"""

from __future__ import annotations

import pickle
from typing import Any


def submit_args(task: Any) -> tuple[Any, bytes]:
    """``(function, argument)`` of the Dask task that runs ``task`` (a ``ChunkTask``) on a worker."""
    return run_pickled, pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)


def run_pickled(task: bytes, shipment: Any = None) -> bytes:
    """Unpickle a chunk, run it (:func:`~thermo_casadi.robustness.chunk.run_chunk`), pickle its result.

    The result goes back pickled too, so whatever passes it on needs nothing of thermo_casadi.

    Parameters
    ----------
    task
        A pickled ``ChunkTask``.
    shipment
        The compiled loop shipped by the client (``LibraryShipment``), or ``None``.

    Returns
    -------
    bytes
        The pickled ``ChunkResult``.
    """
    from .chunk import run_chunk  # here, on the worker: the scheduler only unpickles this module

    return pickle.dumps(run_chunk(pickle.loads(task), shipment), protocol=pickle.HIGHEST_PROTOCOL)

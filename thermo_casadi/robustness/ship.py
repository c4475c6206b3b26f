"""The compiled batch loop shipped to Dask workers as bytes: built once on the client, checked on arrival.

The client builds the library once per controller structure
(:func:`~thermo_casadi.robustness.compiled.batch_library`, per-user cache) and
sends its bytes with their SHA-256 to every worker once (``client.scatter``,
broadcast). A worker checks the SHA-256 of what arrived and stores it in its
own per-user cache under the name the client's cache gives it
(:func:`~thermo_casadi.cache.store`: 0700 folder, owner checked, digest
beside it), so :func:`~thermo_casadi.robustness.batch.simulate_batch` there
finds it built and loads it through :func:`~thermo_casadi.cache.load_verified`
(checked again on a private copy). A worker on another machine needs no C
compiler, and nothing is compiled per chunk or per worker.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..cache import CacheError, cache_dir, cached, digest_path, file_digest, private_tempdir, store
from ..control.law import ControlLaw
from ..safepath import write_atomic

#: What a cached batch library's file name looks like (``compiled.batch_library``): no path parts.
_NAME = re.compile(r"^[0-9a-f]{20}-libbatch\.so$")
#: Libraries installed in this process (by SHA-256): a chunk after the first does nothing.
_INSTALLED: dict[str, Path] = {}


@dataclass(frozen=True)
class LibraryShipment:
    """A built batch library as bytes, with the name and SHA-256 it has in the client's cache.

    Attributes
    ----------
    name
        File name in the cache's ``batch`` folder.
    sha256
        Hex SHA-256 of ``data`` recorded at build.
    data
        The shared library.
    """

    name: str
    sha256: str
    data: bytes


def pack_library(controller: ControlLaw) -> LibraryShipment | None:
    """Build (or find in this user's cache) the batch loop for ``controller`` and read it as a shipment.

    Returns ``None`` where it cannot be built (no C compiler): the workers then
    try themselves, and fall back to the numpy loop with a warning.
    """
    from .compiled import BatchBuildError, batch_library

    try:
        path = batch_library(controller)
    except BatchBuildError:
        return None
    data = path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != digest_path(path).read_text().strip():  # changed since batch_library checked it
        raise CacheError(f"{path}: SHA-256 {digest[:16]}... is not the one recorded at build; refused")
    return LibraryShipment(path.name, digest, data)


def install_library(shipment: LibraryShipment | None) -> Path | None:
    """Put a shipped library into this process's per-user cache, once per process.

    Parameters
    ----------
    shipment
        What the client sent (``None``: nothing to install).

    Returns
    -------
    Path or None
        The library in the cache.

    Raises
    ------
    CacheError
        The bytes do not have the SHA-256 they were sent with, or the name is not a batch library's.
    """
    if shipment is None:
        return None
    done = _INSTALLED.get(shipment.sha256)
    if done is not None:
        return done
    if not _NAME.match(shipment.name):
        raise CacheError(f"shipped batch library {shipment.name!r}: not a batch library's name; refused")
    actual = hashlib.sha256(shipment.data).hexdigest()
    if actual != shipment.sha256:
        raise CacheError(
            f"shipped batch library {shipment.name}: SHA-256 {actual[:16]}... is not the "
            f"{shipment.sha256[:16]}... it was sent with; refused"
        )
    target = cache_dir("batch") / shipment.name
    if not (cached(target) and file_digest(target) == shipment.sha256):
        work = Path(private_tempdir("thermo_casadi_shipped_"))
        staged = work / shipment.name
        write_atomic(staged, shipment.data)  # in a private_tempdir (0700)
        store(staged, target)  # atomic, with the SHA-256 beside it
        shutil.rmtree(work, ignore_errors=True)
    _INSTALLED[shipment.sha256] = target
    return target

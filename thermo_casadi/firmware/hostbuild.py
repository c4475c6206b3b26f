"""gcc build of the firmware for the host: protocol.c, board.c and hal.c as they are, plus host_sim.c.

Libraries are cached under the temporary directory by a hash of every input,
so a board's first start compiles (about a second) and later ones do not.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from .boardfile import SOURCE_DIR, SOURCES
from .build import FirmwareBuildError

HOST_SOURCE = Path(__file__).with_name("host") / "host_sim.c"
GCC_FLAGS = ("-shared", "-fPIC", "-O2", "-Wall", "-Wno-unused-function")


def cache_dir() -> Path:
    """Where compiled host libraries are kept (per user, under the temporary directory)."""
    return Path(tempfile.gettempdir()) / f"thermo_casadi-fw-{os.getuid()}"


def host_sources(overrides: dict[str, str] | None = None) -> dict[str, str]:
    """File name -> text of everything the host library is built from."""
    files = {name: (SOURCE_DIR / name).read_text() for name in SOURCES}
    files.update({h.name: h.read_text() for h in SOURCE_DIR.glob("*.h")})
    files["host_sim.c"] = HOST_SOURCE.read_text()
    files.update(overrides or {})
    return files


def build_host_library(header: str, overrides: dict[str, str] | None = None) -> Path:
    """Compile (or find in the cache) the host library for ``board_config.h`` text ``header``.

    Parameters
    ----------
    header
        The ``board_config.h`` to bake in.
    overrides
        File name -> replacement text (tests build deliberately broken firmware this way).

    Raises
    ------
    FirmwareBuildError
        gcc missing or failing.
    """
    files = host_sources(overrides)
    files["board_config.h"] = header
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    target = cache_dir() / digest.hexdigest()[:20] / "libfirmware.so"
    if target.is_file():
        return target
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise FirmwareBuildError("gcc not found on PATH: the host-compiled firmware needs a C compiler")
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tc-fwhost-") as tmp:
        work = Path(tmp)
        for name, text in files.items():
            (work / name).write_text(text)
        out = work / "libfirmware.so"
        c_files = [*SOURCES, "host_sim.c"]
        proc = subprocess.run(
            [gcc, *GCC_FLAGS, "-I", str(work), "-o", str(out), *c_files],
            cwd=work,
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0:
            raise FirmwareBuildError(f"gcc failed on the firmware: {proc.stderr.strip()[-400:]}")
        partial = target.with_suffix(f".{os.getpid()}.tmp")
        shutil.copy(out, partial)
        os.replace(partial, target)  # atomic: a parallel build never sees half a file
    return target

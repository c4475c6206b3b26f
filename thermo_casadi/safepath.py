"""One rule for every user-supplied name that becomes a file, and writes that stay in their folder.

A name from a job, an experiment, a structure's ``name=`` or a program
becomes a file or folder name inside an output folder (``--out``). It must be
a plain file name: no path separator, no ``..``, no leading dot (a hidden
file, or ``.`` itself), no control characters. :func:`plain_name` refuses
anything else in one line; :func:`inside` joins a name to its folder and
checks that the result, resolved, is still in that folder and is not a
symbolic link, so a planted link in an output folder is not followed.

Every file the package writes into a user's folder goes through
:func:`write_atomic` (or :func:`copy_atomic`): a link at the file's name is
refused, the bytes go to a new file created with ``O_EXCL | O_NOFOLLOW``
next to it, and :func:`os.replace` puts it in place, so a reader never sees
a half-written file and a link planted after the check is replaced, not
followed. Logs that grow row by row use :func:`open_new_for_writing`.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from .errors import ConfigError

#: What :func:`plain_name` allows, for the messages.
PLAIN_NAME_RULE = "a plain file name (no '/' or '\\\\', no '..', no leading '.', no control characters)"


def plain_name(value: object, where: str) -> str:
    """``value`` if it is a plain file name, else a one-line :class:`ConfigError`.

    Parameters
    ----------
    value
        The name as given.
    where
        Where it came from (``file: name``, ``--structure[0] name`` ...), for the message.

    Returns
    -------
    str
        The name, unchanged.

    Raises
    ------
    ConfigError
        ``where = 'value': expected a plain file name ...``.
    """
    ok = (
        isinstance(value, str)
        and value.strip() != ""
        and "/" not in value
        and "\\" not in value
        and os.sep not in value
        and not value.startswith(".")
        and not any(ord(c) < 32 or c == "\x7f" for c in value)
    )
    if not ok:
        raise ConfigError(f"{where} = {value!r}: expected {PLAIN_NAME_RULE}")
    return value  # type: ignore[return-value]


def inside(folder: str | Path, *parts: str, what: str = "--out") -> Path:
    """``folder / parts...``, checked to stay inside ``folder`` and not to be a symbolic link.

    Parameters
    ----------
    folder
        The output folder (need not exist yet).
    *parts
        Relative path parts (each normally a :func:`plain_name`, or a fixed sub-folder like ``models``).
    what
        The option or key that named ``folder``, for the message.

    Returns
    -------
    Path
        The joined path (not resolved: messages show it as the user wrote it).

    Raises
    ------
    ConfigError
        If the path leaves ``folder`` once resolved, or it or a folder on
        the way below ``folder`` is a symbolic link.
    """
    base = Path(folder)
    target = base.joinpath(*parts)
    step = base
    for part in Path(*parts).parts if parts else ():  # a link is named as such, before where it leads
        step = step / part
        if step.is_symlink():
            raise _link_error(step, f"give another {what}")
    try:
        target.resolve().relative_to(base.resolve())
    except ValueError:
        raise ConfigError(
            f"{what} = {str(base)!r}: {str(target)!r} would be written outside it; "
            f"give names that are {PLAIN_NAME_RULE}"
        ) from None
    return target


def refuse_symlink(path: str | Path) -> Path:
    """``path`` if it is not a symbolic link (it may not exist), else a one-line :class:`ConfigError`."""
    path = Path(path)
    if path.is_symlink():
        raise _link_error(path)
    return path


def open_new_for_writing(path: str | Path, mode: str = "w", **kwargs: object):
    """Open ``path`` for writing without following a symbolic link at its last component.

    An existing regular file is truncated; a link is refused
    (``O_NOFOLLOW``), so a link planted where a log goes cannot redirect it.

    Raises
    ------
    ConfigError
        If ``path`` is a symbolic link.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        if Path(path).is_symlink():
            raise _link_error(path) from None
        raise exc
    return os.fdopen(fd, mode, **kwargs)  # type: ignore[call-overload]


def write_atomic(path: str | Path, data: str | bytes, *, encoding: str = "utf-8") -> Path:
    """Write ``data`` to ``path`` atomically, never through a symbolic link; parent folders are created.

    Parameters
    ----------
    path
        The file to write (normally from :func:`inside`).
    data
        Text (encoded with ``encoding``) or bytes.
    encoding
        Encoding of text ``data``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ConfigError
        If ``path`` is a symbolic link.
    OSError
        If the folder cannot be written (the partial file is removed).
    """
    raw = data.encode(encoding) if isinstance(data, str) else data
    return _replace_with(path, lambda fh: fh.write(raw))


def copy_atomic(source: str | Path, path: str | Path) -> Path:
    """Copy the file ``source`` to ``path`` as :func:`write_atomic` writes (a link at ``path`` is refused)."""
    with open(source, "rb") as src:
        return _replace_with(path, lambda fh: shutil.copyfileobj(src, fh))


class StagedFile:
    """A file written in pieces (a stream of records) under a staged name and renamed into place at the end.

    Opened like :func:`_replace_with`'s staged file (a fresh name, created
    exclusively, no link followed); :meth:`finish` flushes it and renames it
    over ``path`` (a link planted there is replaced, never written through).
    Until then, readers of ``path`` see the previous file or none.

    Parameters
    ----------
    path
        The file it becomes (normally from :func:`inside`).
    encoding
        Text encoding.

    Raises
    ------
    ConfigError
        If ``path`` is a symbolic link.
    """

    def __init__(self, path: str | Path, encoding: str = "utf-8") -> None:
        self.path = refuse_symlink(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.staged = self.path.with_name(f".{self.path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
        self._fh = os.fdopen(os.open(self.staged, flags, 0o666), "w", encoding=encoding)

    def write(self, text: str) -> None:
        """Append ``text`` to the staged file."""
        self._fh.write(text)

    def flush(self) -> None:
        """Push what was written to the OS (a crash keeps it in the staged file)."""
        self._fh.flush()

    def finish(self) -> Path:
        """Close the staged file and rename it to ``path``; returns ``path``."""
        self._fh.close()
        os.replace(self.staged, self.path)
        return self.path

    def discard(self) -> None:
        """Close and remove the staged file (``path`` is left as it was)."""
        self._fh.close()
        self.staged.unlink(missing_ok=True)


def _replace_with(path: str | Path, fill: Callable[[BinaryIO], object]) -> Path:
    path = refuse_symlink(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a fresh name, created exclusively: nothing planted can be opened in its place
    staged = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(staged, flags, 0o666)  # the umask decides the mode, as for any new file
    try:
        with os.fdopen(fd, "wb") as fh:
            fill(fh)
        os.replace(staged, path)  # replaces a link planted meanwhile, never writes through it
    except BaseException:
        staged.unlink(missing_ok=True)
        raise
    return path


def _link_error(path: str | Path, fix: str = "write elsewhere") -> ConfigError:
    return ConfigError(f"{path}: is a symbolic link; not followed (remove it or {fix})")

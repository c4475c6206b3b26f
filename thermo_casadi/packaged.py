"""The configs shipped with thermo_casadi, found by name.

The repository keeps them in ``configs/<kind>/<name>.yaml`` (``configs/pcr/
standard_3step.yaml``); a wheel carries the same tree as package data in
``thermo_casadi/configs/`` (``setup.py`` copies it). So that
``thermo-casadi run standard_3step`` works from any folder after a plain
``pip install .``, every loader passes the path it was given through
:func:`resolve_config` with its kind: a path that exists is used as it is;
one that does not, but is a bare name (``standard_3step``,
``standard_3step.yaml``) or ends in ``<kind>/<name>.yaml``
(``configs/pcr/standard_3step.yaml`` typed outside the repository), is the
packaged file of that name. Anything else is left for the loader to report
as not found.
"""

from __future__ import annotations

import difflib
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from .errors import ConfigError

#: Folders of the config tree, by the loader that reads them.
KINDS: tuple[str, ...] = (
    "pcr",
    "models",
    "plants",
    "faults",
    "experiments",
    "identify",
    "calibration",
    "tune",
    "codegen",
    "boards",
)
SUFFIXES = (".yaml", ".yml")


def config_root() -> Path:
    """The folder holding the shipped configs.

    ``thermo_casadi/configs/`` in an installed wheel; in a source checkout
    (editable install, ``PYTHONPATH``) the repository's ``configs/`` next to
    the package.

    Raises
    ------
    ConfigError
        If neither exists (a broken installation).
    """
    package = Path(__file__).resolve().parent
    for root in (package / "configs", package.parent / "configs"):
        if root.is_dir():
            return root
    raise ConfigError(
        f"no shipped configs found (looked in {package / 'configs'} and {package.parent / 'configs'}); "
        "reinstall thermo_casadi"
    )


@dataclass(frozen=True)
class ShippedConfig:
    """One shipped config file.

    Parameters
    ----------
    kind
        Its folder relative to the config root (``pcr``, ``identify/experiments``).
    name
        File name without suffix (``standard_3step``).
    path
        Where it is.
    """

    kind: str
    name: str
    path: Path

    @property
    def key(self) -> str:
        """``kind/name``, unique across the tree."""
        return f"{self.kind}/{self.name}"

    def summary(self, width: int = 72) -> str:
        """One line: the file's ``description``, else its first comment, else its ``name``."""
        text = self.path.read_text(encoding="utf-8")
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError:
            data = None
        data = data if isinstance(data, dict) else {}
        comments = [x.lstrip("# ").strip() for x in text.splitlines() if x.startswith("#")]
        candidates = [data.get("description"), next((c for c in comments if c), None), data.get("name")]
        line = next((c for c in candidates if isinstance(c, str) and c.strip()), "")
        line = " ".join(line.split())
        return line if len(line) <= width else line[: width - 3] + "..."


def shipped_configs(root: Path | None = None) -> list[ShippedConfig]:
    """Every shipped config, sorted by kind and name."""
    root = root or config_root()
    found = [
        ShippedConfig(p.parent.relative_to(root).as_posix(), p.stem, p)
        for p in root.rglob("*")
        if p.suffix in SUFFIXES and p.is_file()
    ]
    return sorted(found, key=lambda c: (c.kind, c.name))


def _stem(name: str) -> str:
    for suffix in SUFFIXES:
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def find_config(name: str, kinds: str | tuple[str, ...] | None = None) -> ShippedConfig:
    """The shipped config called ``name`` (``standard_3step`` or ``pcr/standard_3step``).

    Parameters
    ----------
    name
        A name, optionally with ``.yaml`` and a ``kind/`` prefix.
    kinds
        Folders to look in (default: all; then the name must be unique).

    Returns
    -------
    ShippedConfig

    Raises
    ------
    ConfigError
        Unknown (with a "did you mean") or ambiguous name.
    """
    wanted = _stem(str(name).replace("\\", "/"))
    kinds = (kinds,) if isinstance(kinds, str) else kinds
    every = shipped_configs()
    pool = [c for c in every if kinds is None or c.kind in kinds]
    if "/" in wanted:
        hits = [c for c in every if c.key == wanted or c.key.endswith("/" + wanted)]
    else:
        hits = [c for c in pool if c.name == wanted]
    if len(hits) == 1:
        return hits[0]
    where = f"{'/'.join(kinds)} " if kinds else ""
    if not hits:
        close = difflib.get_close_matches(wanted.rsplit("/", 1)[-1], [c.name for c in pool], n=1, cutoff=0.6)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ConfigError(
            f"{name!r}: no such file, and no shipped {where}config of that name{hint}; "
            "list them with 'thermo-casadi configs list'"
        )
    raise ConfigError(
        f"{name!r} names several shipped configs: {', '.join(c.key for c in hits)}; say which, e.g. "
        f"{hits[0].key!r}"
    )


def resolve_config(path: str | Path, kinds: str | tuple[str, ...] | None = None) -> Path:
    """``path`` if it exists, else the shipped config it names, else ``path`` unchanged.

    A bare name that is neither a file here nor a shipped config is an error
    naming the closest shipped one.

    Parameters
    ----------
    path
        What the user (or a config file) gave.
    kinds
        The loader's folders (``"pcr"``, ``("plants",)``); ``None``: any, if unique.

    Returns
    -------
    Path
        The file to read; a missing one is for the loader to report.

    Raises
    ------
    ConfigError
        If a bare name matches no shipped config or several.
    """
    p = Path(path).expanduser()
    if p.exists():
        return p
    parts = p.parts
    kinds = (kinds,) if isinstance(kinds, str) else kinds
    if len(parts) == 1:  # a bare name: a shipped config, or an error that lists what there is
        return find_config(parts[0], kinds).path
    if len(parts) >= 2 and p.suffix in SUFFIXES:  # .../<kind>/<name>.yaml, the kind named by the path
        match = [
            c for c in shipped_configs() if "/".join(parts[-(c.key.count("/") + 1) :]) == c.key + p.suffix
        ]
        if len(match) == 1:
            return match[0].path
    return p


def copy_config(name: str, folder: str | Path, *, overwrite: bool = False) -> Path:
    """Copy the shipped config ``name`` into ``folder`` to start from; returns the new file.

    References to other shipped files in it (``model: ../models/x.yaml``)
    keep working in the copy: they resolve to the shipped file of that
    name as long as no such file exists next to the copy.

    Raises
    ------
    ConfigError
        Unknown or ambiguous name, ``folder`` is a file, or the target exists
        (unless ``overwrite``).
    """
    config = find_config(name)
    folder = Path(folder).expanduser()
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{folder}: is a file; expected a folder to copy {config.key} into")
    target = folder / config.path.name
    if target.exists() and not overwrite:
        raise ConfigError(f"{target}: already exists; remove it or pass --force to overwrite")
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(config.path, target)
    return target

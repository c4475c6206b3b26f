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
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from .errors import ConfigError
from .safepath import write_atomic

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
    "robustness",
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


def shipped_file(relative: str) -> Path:
    """A shipped file by its path under the configs root (``tune/tclab_gains.json``)."""
    return config_root().joinpath(*relative.split("/"))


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

    A shipped config is named by its name (``tclab``), its ``kind/name``
    (``tune/tclab``) or its path's last folders (``tune/tclab.yaml``). A bare
    name that is neither a file here nor a shipped config is an error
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
    if len(parts) >= 2 and p.suffix not in SUFFIXES and not p.is_absolute():
        try:  # <kind>/<name>, as find_config and 'configs show' take it; else the loader's "not found"
            return find_config("/".join(parts)).path
        except ConfigError:
            pass
    return p


def shipped_reference(value: str, kinds: str | tuple[str, ...] | None = None) -> Path | None:
    """The shipped config a reference inside a config file names, or ``None``.

    A reference (``plant: ../plants/paper_model4.yaml``) is first a file
    relative to the referencing file (the caller's job); when there is none,
    it may name a shipped config: by its path's last folders
    (``../plants/paper_model4.yaml``, ``plants/paper_model4.yaml``), or, with
    ``kinds``, by name (``paper_model4``, ``plants/paper_model4``).

    Parameters
    ----------
    value
        The reference as written in the file.
    kinds
        The folders the referenced loader reads; ``None``: only the path form.

    Returns
    -------
    Path or None
        The shipped file, or ``None`` when ``value`` names none.

    Raises
    ------
    ConfigError
        If a name (with ``kinds``) matches several shipped configs, or is a
        bare name without a suffix (``paper_modle4``) that matches none (with
        a "did you mean").
    """
    p = Path(str(value).replace("\\", "/"))
    parts = [x for x in p.parts if x not in ("..", ".")]
    if not parts or p.is_absolute():
        return None
    if p.suffix in SUFFIXES:
        match = [
            c for c in shipped_configs() if "/".join(parts[-(c.key.count("/") + 1) :]) == c.key + p.suffix
        ]
        if len(match) == 1:
            return match[0].path
    if kinds is not None and ".." not in p.parts:
        try:
            return find_config("/".join(parts), kinds).path
        except ConfigError:
            if len(parts) == 1 and p.suffix not in SUFFIXES:
                raise  # a bare name; a missing 'x.yaml' is the loader's 'file not found', with its path
    return None


#: What a string value ends with when it is a reference to another file (``plant: ../plants/x.yaml``).
_REFERENCE_SUFFIXES = (*SUFFIXES, ".json")


def _references(data: object) -> set[str]:
    """Every string in a parsed YAML tree that looks like a relative file reference."""
    if isinstance(data, dict):
        return set().union(*(_references(v) for v in data.values())) if data else set()
    if isinstance(data, list):
        return set().union(*(_references(v) for v in data)) if data else set()
    if isinstance(data, str) and data.endswith(_REFERENCE_SUFFIXES) and not Path(data).is_absolute():
        return {data}
    return set()


def portable_text(config: ShippedConfig) -> str:
    """The text of ``config`` with its relative references rewritten to work from any folder.

    A reference to another shipped config becomes its ``kind/name.yaml``
    (found relative to the copy first, so a copy of that file next to it
    wins, else the shipped one); a reference to any other file becomes the
    absolute path it named from the shipped file. Comments and layout are
    kept: only the reference strings change.

    Parameters
    ----------
    config
        The shipped config.

    Returns
    -------
    str
        The rewritten text.
    """
    text = config.path.read_text(encoding="utf-8")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    root = config_root().resolve()
    for ref in sorted(_references(data), key=len, reverse=True):
        target = (config.path.parent / ref).resolve()
        if target.is_file() and target.is_relative_to(root):
            new = target.relative_to(root).as_posix()
        else:
            new = str(target)
        text = re.sub(rf"(?<![\w./-]){re.escape(ref)}(?![\w./-])", lambda _m, new=new: new, text)
    return text


def copy_config(name: str, folder: str | Path, *, overwrite: bool = False) -> Path:
    """Copy the shipped config ``name`` into ``folder`` to start from; returns the new file.

    References to other files in it (``plant: ../plants/paper_model4.yaml``)
    are rewritten by :func:`portable_text`, so the copy loads from any folder.

    Raises
    ------
    ConfigError
        Unknown or ambiguous name, ``folder`` (or a parent) is a file, the
        target is a folder, or the target exists (unless ``overwrite``).
    """
    config = find_config(name)
    folder = Path(folder).expanduser()
    for p in (folder, *folder.parents):
        if p.exists() and not p.is_dir():
            where = "" if p == folder else f" ({p} is a file)"
            raise ConfigError(f"{folder}: is a file{where}; expected a folder to copy {config.key} into")
    target = folder / config.path.name
    if target.is_dir():
        raise ConfigError(f"{target}: is a folder; remove it or copy {config.key} into another folder")
    if target.exists() and not overwrite:
        raise ConfigError(f"{target}: already exists; remove it or pass --force to overwrite")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_atomic(target, portable_text(config))  # a link planted at the target is refused
    except OSError as exc:
        raise ConfigError(f"{target}: cannot write ({exc.strerror})") from None
    return target

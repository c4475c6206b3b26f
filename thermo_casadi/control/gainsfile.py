"""Reading ``gains.json`` (written by ``thermo-casadi tune``), strictly."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..config import ConfigReader, check_number
from ..errors import ConfigError
from ..model import HammersteinModel, model_from_reader
from .pi import DISCRETISATIONS


def read_gains_json(path: str | Path) -> tuple[dict[str, Any], HammersteinModel | None]:
    """``(mapping, model or None)`` of a ``gains.json``.

    Raises
    ------
    ConfigError
        Missing or unreadable file, ``kc``/``ti_s`` (or ``reference_tau_s``) not positive numbers, an
        unknown ``discretisation``, or a bad embedded model (naming file and key).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found (write it with thermo-casadi tune)") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a readable gains.json ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a JSON object with kc and ti_s")
    for key in ("kc", "ti_s"):
        check_number(data.get(key), f"{path}: {key}", minimum=0, exclusive_minimum=True)
    if "reference_tau_s" in data:
        check_number(data["reference_tau_s"], f"{path}: reference_tau_s", minimum=0, exclusive_minimum=True)
    disc = data.get("discretisation", "before")
    if disc not in DISCRETISATIONS:
        raise ConfigError(f"{path}: discretisation = {disc!r}: expected one of {', '.join(DISCRETISATIONS)}")
    model = None
    if isinstance(data.get("model"), dict):
        entry = {k: v for k, v in data["model"].items() if k != "path"}
        model = model_from_reader(ConfigReader(entry, source=path, prefix="model"))
    return data, model

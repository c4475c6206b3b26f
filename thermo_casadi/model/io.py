"""Model YAML files: strict reading and writing.

Layout (see ``docs/file-formats.md``)::

    name: paper_table1_model4
    source: free text
    structure: {n: 2, m: 2, input: v2, zero: true}   # optional delay: 3 (samples)
    params: {a1: 2.657, a2: 0.281, b1: 9.781, b2: 2.236, p1: 0.0129}
    ambient_c: 25.0
    dt_s: 0.055
    film: {r0_ohm: 100.0, a_per_c: 3.9083e-3, b_per_c2: -5.775e-7}   # input: power only
    input_channel: {column: heater1_pct, unit: '%'}   # optional: made with another input than voltage_v
"""

from __future__ import annotations

from pathlib import Path

import yaml

from ..config import ConfigReader
from ..errors import ConfigError
from ..safepath import write_atomic
from .film import Film
from .hammerstein import HammersteinModel, check_params
from .structure import INPUT_KINDS, POLE_KINDS, Structure

MODEL_KEYS = ("name", "source", "structure", "params", "ambient_c", "dt_s", "film", "input_channel")
INPUT_CHANNEL_KEYS = ("column", "unit")
FILM_KEYS = ("r0_ohm", "a_per_c", "b_per_c2")
STRUCTURE_KEYS = ("n", "m", "input", "zero", "zeros", "poles", "delay")


def structure_from_reader(reader: ConfigReader) -> Structure:
    """Read ``{n, m, input, zero, zeros, poles, delay}``.

    Defaults: m 1, input v2, zero true (``zeros``, the number of free zeros
    ``0 .. n-1``, overrides it), poles free, delay 0 samples (a fraction such
    as 2.5 is the exact hold of that dead time).
    """
    reader.check_keys(STRUCTURE_KEYS, required=("n",))
    n = reader.integer("n", minimum=1)
    delay = reader.number("delay", 0.0, minimum=0.0)
    try:
        return Structure(
            n=n,
            m=reader.integer("m", 1, minimum=1),
            input=reader.choice("input", INPUT_KINDS, "v2"),  # type: ignore[arg-type]
            zero=reader.boolean("zero", True),
            zeros=reader.integer("zeros", minimum=0) if reader.has("zeros") else None,
            poles=reader.choice("poles", POLE_KINDS, "free"),
        ).with_delay(delay)
    except ConfigError as exc:
        raise ConfigError(f"{reader.where()}: {exc}") from None


def model_from_reader(reader: ConfigReader, default_name: str = "model") -> HammersteinModel:
    """Build a model from a reader positioned on a model mapping."""
    reader.check_keys(MODEL_KEYS, required=("structure", "params"))
    structure = structure_from_reader(reader.section("structure"))
    params = check_params(structure, reader.raw("params"), where=reader.where("params"))
    film = None
    if reader.has("film"):
        sub = reader.section("film")
        sub.check_keys(FILM_KEYS, required=FILM_KEYS)
        film = Film(sub.number("r0_ohm"), sub.number("a_per_c"), sub.number("b_per_c2"))
    channel = None
    if reader.has("input_channel"):  # the input it was made with (a TCLab's heater 1 in %)
        sub = reader.section("input_channel")
        sub.check_keys(INPUT_CHANNEL_KEYS, required=INPUT_CHANNEL_KEYS)
        channel = {"column": sub.string("column"), "unit": sub.string("unit")}
    return HammersteinModel(
        structure=structure,
        params=params,
        ambient_c=reader.ambient("ambient_c", 25.0),
        dt_s=reader.number("dt_s", 0.055, minimum=0.0, exclusive_minimum=True),
        name=reader.string("name", default_name),
        source=reader.string("source", ""),
        film=film,
        input_channel=channel,
    )


def load_model(path: str | Path) -> HammersteinModel:
    """Read a model YAML file.

    Raises
    ------
    ConfigError
        Naming the file, key and value of the first problem found.
    """
    path = Path(path)
    return model_from_reader(ConfigReader.from_file(path, "models"), default_name=path.stem)


def save_model(model: HammersteinModel, path: str | Path) -> Path:
    """Write ``model`` as YAML (parent folders are created) and return the path."""
    path = Path(path)
    try:
        write_atomic(path, yaml.safe_dump(model.to_dict(), sort_keys=False))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write model ({exc.strerror})") from None
    return path

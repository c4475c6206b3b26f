"""Experiment files (``configs/experiments/*.yaml``): what to apply, for how long, with which fan policy."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..channels import column_unit
from ..config import ConfigReader
from ..deprecation import renamed_fields, warn_user_renamed
from ..errors import ConfigError
from ..safepath import plain_name
from . import signals
from .replay import file_sha256, read_replay

FAN_POLICIES = ("always_on", "cooling", "off")  # the words of run --fan
#: Old fan-policy values, read under the new name with a warning (``docs/file-formats.md``).
RENAMED_FAN_POLICIES = {"while_cooling": "cooling"}
INPUT_KINDS = ("step", "prbs", "multilevel", "schedule", "replay")
REPLAY = "replay"
#: The units an open-loop input may be in, with the largest value a file may ask for: the DAQ
#: board's heater volts (keys ``v0_v``, ``low_v`` ...), a TCLab's heater % (``v0_pct``, ``low_pct`` ...).
INPUT_LIMITS = {"V": 5.0, "%": 100.0}
TOP_KEYS = ("name", "description", "duration_s", "dt_s", "fan", "max_temperature_c", "input", "pi")
INPUT_KEYS = {
    "step": ("kind", "v0_v", "v1_v", "at_s"),
    "prbs": ("kind", "low_v", "high_v", "bit_s", "order", "seed"),
    "multilevel": ("kind", "levels_v", "hold_s", "seed"),
    "schedule": ("kind", "points", "unit"),
    "replay": ("kind", "csv", "column", "time_column"),
}
#: The keys of a heater-% input (a TCLab): the volt keys with ``_pct`` for ``_v``.
PCT_INPUT_KEYS = {
    kind: tuple(k[:-2] + "_pct" if k.endswith("_v") else k for k in keys) for kind, keys in INPUT_KEYS.items()
}
PI_KEYS = ("kc_v2_per_c", "ti_s", "setpoints", "dither")
DITHER_KEYS = ("amplitude_v2", "bit_s", "order", "seed")


@dataclass(frozen=True)
class PISettings:
    """A simple PI on ``u = v^2`` with conditional-integration anti-windup.

    ``u = kc (e + I / ti)``, ``v = sqrt(clip(u + dither, 0, v_max_v^2))``; the
    integral ``I`` stops while ``u`` is clipped and ``e`` drives it further out.
    """

    kc_v2_per_c: float
    ti_s: float
    setpoints: tuple[tuple[float, float], ...]
    dither_amplitude_v2: float = 0.0
    dither_bit_s: float = 0.22
    dither_order: int = 9
    dither_seed: int = 1


@renamed_fields({"sample_time_s": "dt_s"})
@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment.

    Parameters
    ----------
    name, description
        Labels (the output files are named after ``name``).
    duration_s
        Length of the record.
    dt_s
        Host loop period (a lock-step board's own period wins, see ``docs/board.md``).
    fan
        ``always_on``, ``cooling`` (on while the heater command is 0 V or, under PI,
        while the chip is more than 1 C above its set point) or ``off``.
    max_temperature_c
        Software limit: the run stops with the heater off above it.
    input
        Open-loop input: the mapping of ``input:`` (``None`` under PI).
    pi
        PI settings (``None`` in open loop).
    source
        The file it came from.
    """

    name: str
    duration_s: float
    dt_s: float = 0.055
    fan: str = "always_on"
    max_temperature_c: float = 110.0
    input: dict[str, Any] | None = None
    pi: PISettings | None = None
    description: str = ""
    source: str = ""

    @property
    def input_unit(self) -> str:
        """The unit of the open-loop input (``V``, or ``%`` for a TCLab's heater); ``V`` under PI."""
        return str((self.input or {}).get("unit", "V"))

    @property
    def mode(self) -> str:
        """``"open_loop"`` or ``"pi"``."""
        return "pi" if self.pi is not None else "open_loop"

    def n_samples(self, dt_s: float) -> int:
        """Samples in ``duration_s`` at ``dt_s``."""
        return max(1, round(self.duration_s / dt_s))

    def voltage_plan(self, dt_s: float) -> np.ndarray:
        """Open loop: the heater voltage of every sample."""
        assert self.input is not None  # only called in open loop
        n, i = self.n_samples(dt_s), self.input
        kind = i["kind"]
        s = "_pct" if self.input_unit == "%" else "_v"  # the keys carry the unit
        if kind == "step":
            return signals.step(n, dt_s, i["v0" + s], i["v1" + s], i["at_s"])
        if kind == "prbs":
            return signals.prbs(n, dt_s, i["low" + s], i["high" + s], i["bit_s"], i["order"], i["seed"])
        if kind == "multilevel":
            return signals.multilevel(n, dt_s, i["levels" + s], i["hold_s"], i["seed"])
        return signals.schedule(n, dt_s, i["points"])  # schedule, and replay's recorded pairs

    def setpoint_plan(self, dt_s: float) -> np.ndarray:
        """PI: the set point of every sample."""
        assert self.pi is not None  # only called under PI
        return signals.schedule(self.n_samples(dt_s), dt_s, self.pi.setpoints)

    def dither_plan(self, dt_s: float) -> np.ndarray:
        """PI: the PRBS added to ``u`` (zeros without dither)."""
        assert self.pi is not None
        n, pi = self.n_samples(dt_s), self.pi
        if pi.dither_amplitude_v2 == 0:
            return np.zeros(n)
        a = pi.dither_amplitude_v2
        return signals.prbs(n, dt_s, -a, a, pi.dither_bit_s, pi.dither_order, pi.dither_seed)

    def to_dict(self) -> dict[str, Any]:
        """Machine-readable form for the dataset sidecar."""
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "mode": self.mode,
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "fan": self.fan,
            "max_temperature_c": self.max_temperature_c,
            "source": self.source,
        }
        if self.input is not None:
            out["input"] = dict(self.input)
            if self.input["kind"] == "replay":  # the file and its hash, not thousands of pairs
                out["input"]["points"] = len(self.input["points"])
        if self.pi is not None:
            from dataclasses import asdict

            out["pi"] = asdict(self.pi)
        return out


#: Old experiment-file keys, read under the new name with a warning (``docs/file-formats.md``).
RENAMED_KEYS = {"sample_time_s": "dt_s"}


def _points(reader: ConfigReader, key: str, what: str) -> tuple[tuple[float, float], ...]:
    value = reader.raw(key)
    expected = f"a list of [time_s, {what}] pairs starting at time 0, times increasing"
    if not isinstance(value, list) or not value:
        raise reader.error(key, value, expected)
    pts = []
    for p in value:
        if (
            not isinstance(p, list | tuple)
            or len(p) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in p)
        ):
            raise reader.error(key, value, expected)
        pts.append((float(p[0]), float(p[1])))
    times = [p[0] for p in pts]
    if times[0] != 0 or any(b <= a for a, b in itertools.pairwise(times)):
        raise reader.error(key, value, expected)
    return tuple(pts)


def _unit_of_keys(reader: ConfigReader, kind: str) -> str:
    """``%`` when the input's value keys end in ``_pct`` (``v0_pct``), a schedule's ``unit``; else ``V``."""
    if kind == "schedule":
        return reader.choice("unit", tuple(INPUT_LIMITS), "V")
    return "%" if any(str(k).endswith("_pct") for k in reader.data) else "V"


def _input(reader: ConfigReader) -> dict[str, Any]:
    kind = reader.choice("kind", INPUT_KINDS)
    if kind == REPLAY:
        reader.check_keys(INPUT_KEYS[REPLAY], required=("kind", "csv"))
        return _replay(reader)
    unit = _unit_of_keys(reader, kind)
    keys = PCT_INPUT_KEYS[kind] if unit == "%" else INPUT_KEYS[kind]
    reader.check_keys(keys, required=keys[:2] if kind != "schedule" else ("points",))
    v_limit = INPUT_LIMITS[unit]
    s = "_pct" if unit == "%" else "_v"
    what = "heater %" if unit == "%" else "voltages"
    tagged = {"unit": unit} if unit != "V" else {}  # a DAQ input reads as it always did
    volt = {"minimum": 0.0, "maximum": v_limit}
    pos = {"minimum": 0.0, "exclusive_minimum": True}
    if kind == "step":
        return {
            "kind": kind,
            "v0" + s: reader.number("v0" + s, **volt),
            "v1" + s: reader.number("v1" + s, **volt),
            "at_s": reader.number("at_s", minimum=0.0),
            **tagged,
        }
    if kind == "prbs":
        order = reader.integer("order", 9, minimum=5)
        if order not in signals.LFSR_TAPS:
            raise reader.error("order", order, f"one of {', '.join(map(str, signals.LFSR_TAPS))}")
        return {
            "kind": kind,
            "low" + s: reader.number("low" + s, **volt),
            "high" + s: reader.number("high" + s, **volt),
            "bit_s": reader.number("bit_s", **pos),
            "order": order,
            "seed": reader.integer("seed", 1, minimum=1),
            **tagged,
        }
    if kind == "multilevel":
        levels = reader.number_list("levels" + s)
        if len(levels) < 2 or not all(0 <= x <= v_limit for x in levels):
            raise reader.error("levels" + s, levels, f"at least 2 {what} in 0 .. {v_limit:g}")
        return {
            "kind": kind,
            "levels" + s: levels,
            "hold_s": reader.number("hold_s", **pos),
            "seed": reader.integer("seed", 1, minimum=0),
            **tagged,
        }
    points = _points(reader, "points", "volts" if unit == "V" else unit)
    if not all(0 <= v <= v_limit for _, v in points):
        raise reader.error("points", reader.raw("points"), f"{what} in 0 .. {v_limit:g}")
    return {"kind": kind, "points": [list(p) for p in points], **tagged}


def _replay(reader: ConfigReader) -> dict[str, Any]:
    path = reader.path("csv")
    column = reader.string("column", "voltage_v")
    unit = column_unit(column, "V")  # heater1_pct: a TCLab's heater %
    if unit not in INPUT_LIMITS:
        raise reader.error("column", column, "a heater column in V (voltage_v) or % (heater1_pct)")
    v_limit = INPUT_LIMITS[unit]
    points = read_replay(path, column, reader.string("time_column", "t_s"))
    bad = [(k, v) for k, (_, v) in enumerate(points) if not 0 <= v <= v_limit]
    if bad:
        k, v = bad[0]
        what = "volts" if unit == "V" else unit
        raise ConfigError(
            f"{reader.where('csv')}: {path}, line {k + 2}, column {column!r} = {v:g}: expected {what} in "
            f"0 .. {v_limit:g} ({len(bad)} such value(s))"
        )
    return {
        "kind": "replay",
        **({"unit": unit} if unit != "V" else {}),
        "csv": str(path),
        "column": column,
        "sha256": file_sha256(path),
        "duration_s": points[-1][0],
        "points": [list(p) for p in points],
    }


def _pi(reader: ConfigReader) -> PISettings:
    reader.check_keys(PI_KEYS, required=("kc_v2_per_c", "ti_s", "setpoints"))
    dither = reader.section("dither", {})
    dither.check_keys(DITHER_KEYS)
    order = dither.integer("order", 9, minimum=5)
    if order not in signals.LFSR_TAPS:
        raise dither.error("order", order, f"one of {', '.join(map(str, signals.LFSR_TAPS))}")
    return PISettings(
        kc_v2_per_c=reader.number("kc_v2_per_c", minimum=0.0, exclusive_minimum=True),
        ti_s=reader.number("ti_s", minimum=0.0, exclusive_minimum=True),
        setpoints=_points(reader, "setpoints", "set point C"),
        dither_amplitude_v2=dither.number("amplitude_v2", 0.0, minimum=0.0),
        dither_bit_s=dither.number("bit_s", 0.22, minimum=0.0, exclusive_minimum=True),
        dither_order=order,
        dither_seed=dither.integer("seed", 1, minimum=1),
    )


def experiment_from_reader(reader: ConfigReader, name: str = "experiment") -> ExperimentConfig:
    """Build an :class:`ExperimentConfig` (strict: unknown keys are errors)."""
    reader = reader.renamed(RENAMED_KEYS)
    reader.check_keys(TOP_KEYS, required=("duration_s",))
    if reader.has("input") == reader.has("pi"):
        raise ConfigError(
            f"{reader.where()}: give exactly one of 'input' (open loop on the heater voltage) "
            "or 'pi' (closed loop on set points)"
        )
    config = ExperimentConfig(
        name=plain_name(reader.string("name", name), reader.where("name")),
        description=reader.string("description", ""),
        duration_s=reader.number("duration_s", minimum=0.0, exclusive_minimum=True),
        dt_s=reader.number("dt_s", 0.055, minimum=0.005, maximum=10.0),
        fan=_fan(reader),
        max_temperature_c=reader.number("max_temperature_c", 110.0, minimum=30.0, maximum=150.0),
        input=_input(reader.section("input")) if reader.has("input") else None,
        pi=_pi(reader.section("pi")) if reader.has("pi") else None,
        source=str(reader.source or ""),
    )
    if config.pi is not None:  # a set point at or over the software limit would only trip
        pi = reader.section("pi")
        for t, sp in config.pi.setpoints:
            if not -273.15 < sp < config.max_temperature_c:
                raise ConfigError(
                    f"{pi.where('setpoints')}: set point {sp:g} C at {t:g} s: expected below "
                    f"max_temperature_c = {config.max_temperature_c:g} C (and above -273.15 C)"
                )
    return config


def _fan(reader: ConfigReader) -> str:
    """The fan policy; the old ``while_cooling`` reads as ``cooling`` with a warning."""
    value = reader.raw("fan", "always_on")
    if isinstance(value, str) and value in RENAMED_FAN_POLICIES:
        warn_user_renamed(f"fan: {value}", f"fan: {RENAMED_FAN_POLICIES[value]}", where=reader.where())
        return RENAMED_FAN_POLICIES[value]
    return reader.choice("fan", FAN_POLICIES, "always_on")


def load_experiment(path: str | Path) -> ExperimentConfig:
    """Read an experiment YAML file."""
    path = Path(path)
    reader = ConfigReader.from_file(path, ("experiments", "identify/experiments"))
    return experiment_from_reader(reader, name=path.stem)

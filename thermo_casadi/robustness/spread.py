"""A batch of chips: the spread of plant parameters, and samples drawn from it.

Two sources, usable together:

* a **spread YAML** (``docs/robustness.md``): relative or absolute spreads
  per plant parameter, uniform or normal, around a base plant::

      plant: configs/plants/paper_model4.yaml   # base chip (default: paper model 4)
      distribution: uniform                     # default of every entry
      parameters:
        time_scale: {relative: 0.10}            # all thermal time constants x (1 +- 10 %)
        gain: {relative: 0.08}                  # DC gain x (1 +- 8 %)
        ambient_c: {absolute: 2.0}              # +- 2 C
        noise_std_c: {relative: 0.5, distribution: normal}
        v_max_v: {relative: 0.02}               # the supply

  ``time_scale`` and ``gain`` apply to both plant kinds; the Hammerstein
  parameters (``a1``, ``b2``, ``p1`` ...) and the network's (``C1_j_per_k``,
  ``R0_ohm`` ...) can be spread directly. ``uniform`` draws within
  ``+-spread``; ``normal`` has ``spread`` as its standard deviation.
* an **identification's covariance** (``result.json`` of ``thermo-casadi
  identify``): the model's parameters (and the ambient, if estimated) drawn
  from ``N(estimate, covariance)`` of the chosen model. Draws that give an
  unstable model, a DC gain <= 0, or a polynomial that cannot be inverted up
  to the heater limit are counted and reported, not run.

Every chip gets its own noise seed, so a chip can be replayed alone.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..board.simconfig import SimConfig, default_sim_config, load_sim_config, plant_file_dict
from ..config import ConfigReader
from ..control.inversion import increasing_range
from ..deprecation import renamed_kwargs
from ..errors import ConfigError
from ..model import HammersteinModel, Structure
from ..plant import NetworkParams

SPREAD_KEYS = ("plant", "distribution", "parameters", "name", "description")
ENTRY_KEYS = ("relative", "absolute", "distribution")
DISTRIBUTIONS = ("uniform", "normal")
#: Spreads that mean the same on every plant kind.
COMMON_PARAMETERS = ("time_scale", "gain", "ambient_c", "noise_std_c", "v_max_v", "supply_quadratic_per_v")
NETWORK_PARAMETERS = tuple(f.name for f in fields(NetworkParams) if f.name != "ambient_c")


@dataclass(frozen=True)
class Spread:
    """How one parameter varies from chip to chip.

    Attributes
    ----------
    name
        Parameter (see :data:`COMMON_PARAMETERS`, the model's or the network's names).
    size
        Half-width (uniform) or standard deviation (normal).
    relative
        ``size`` is a fraction of the base value (else in the parameter's units).
    distribution
        ``uniform`` or ``normal``.
    """

    name: str
    size: float
    relative: bool
    distribution: str = "uniform"

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` deviations: factors ``1 + d`` if relative, offsets ``d`` otherwise."""
        if self.distribution == "uniform":
            d = rng.uniform(-self.size, self.size, n)
        else:
            d = rng.normal(0.0, self.size, n)
        return 1.0 + d if self.relative else d

    def apply(self, nominal: float, deviation: float) -> float:
        """The value one deviation of :meth:`draw` makes of ``nominal``.

        Parameters
        ----------
        nominal
            The base value.
        deviation
            A factor (relative) or an offset, as :meth:`draw` gives it.

        Returns
        -------
        float
            ``nominal * deviation`` if relative, else ``nominal + deviation``.
        """
        return nominal * deviation if self.relative else nominal + deviation


@dataclass(frozen=True)
class SpreadSpec:
    """A base chip and the parameters that spread around it.

    Attributes
    ----------
    base
        The nominal chip (plant file contents).
    spreads
        One entry per spread parameter.
    source
        Where it was read from.
    """

    base: SimConfig
    spreads: tuple[Spread, ...] = ()
    source: str = ""

    def describe(self) -> list[dict[str, Any]]:
        """The spreads as JSON-ready rows."""
        return [
            {"parameter": s.name, "size": s.size, "relative": s.relative, "distribution": s.distribution}
            for s in self.spreads
        ]


def spread_from_reader(reader: ConfigReader, base: SimConfig | None = None) -> SpreadSpec:
    """Read a spread mapping (strict); ``base`` overrides its ``plant:``."""
    reader.check_keys(SPREAD_KEYS)
    if base is None:
        path = reader.path("plant", kind="plants") if reader.has("plant") else None
        if path is not None and not path.is_file():
            raise ConfigError(
                f"{reader.where('plant')} = {reader.raw('plant')!r}: plant file {path} not found"
            )
        base = load_sim_config(path) if path is not None else default_sim_config()
    default = reader.choice("distribution", DISTRIBUTIONS, "uniform")
    allowed = COMMON_PARAMETERS + (
        tuple(base.model.structure.param_names) if base.model is not None else NETWORK_PARAMETERS
    )
    return SpreadSpec(base, read_spreads(reader, allowed, default), str(reader.source or ""))


def read_spreads(
    reader: ConfigReader,
    allowed: tuple[str, ...],
    default: str,
    factors: tuple[str, ...] = ("time_scale", "gain"),
) -> tuple[Spread, ...]:
    """The ``parameters:`` entries of a spread mapping (none without the key).

    Parameters
    ----------
    reader
        The spread file's top level.
    allowed
        The parameter names the base plant has.
    default
        The file's ``distribution``.
    factors
        Parameters whose relative spread must stay below 1 (a factor that must stay > 0).

    Returns
    -------
    tuple of Spread
    """
    if not reader.has("parameters"):
        return ()
    params = reader.section("parameters")
    params.check_keys(allowed)
    spreads = []
    for name in params.data:
        entry = params.section(name)
        entry.check_keys(ENTRY_KEYS)
        if entry.has("relative") == entry.has("absolute"):
            raise entry.error(name, entry.data, "exactly one of 'relative' or 'absolute'")
        key = "relative" if entry.has("relative") else "absolute"
        size = entry.number(key, minimum=0.0)
        if key == "relative" and size >= 1.0 and name in factors:
            raise entry.error(key, size, "a relative spread below 1 (a factor must stay > 0)")
        spreads.append(
            Spread(name, size, key == "relative", entry.choice("distribution", DISTRIBUTIONS, default))
        )
    return tuple(spreads)


def load_spread(path: str | Path, base: SimConfig | None = None) -> SpreadSpec:
    """Read a spread YAML file (see the module docstring)."""
    return spread_from_reader(ConfigReader.from_file(path, "robustness"), base)


# -- chips from a spread -------------------------------------------------------------------------
def chip_seed(seed: int, index: int) -> int:
    """The noise seed of chip ``index`` of a batch drawn with ``seed`` (each chip its own stream)."""
    return (int(seed) * 1_000_003 + index + 1) % 2**31


def scale_time(model: HammersteinModel, k: float) -> dict[str, float]:
    """Parameters of ``model`` with every time constant times ``k`` (same DC gain, same zero shape)."""
    s = model.structure
    out = dict(model.params)
    for i, name in enumerate(s.a_names, start=1):
        # a_i multiplies s^(n-i): a_i / k^i; a pole rate r_i (poles: real) is 1 / tau_i: r_i / k
        out[name] = out[name] / (k if s.poles == "real" else k**i)
    for i, name in enumerate(s.b_names, start=1):  # b_i multiplies s^(n-i): b_i / k^i keeps b_n / a_n
        out[name] = out[name] / k**i
    return out


def _apply(base: SimConfig, draws: Mapping[str, float], spreads: Mapping[str, Spread]) -> SimConfig:
    """One chip: ``base`` with the drawn factors / offsets applied."""

    def value(name: str, nominal: float) -> float:
        return spreads[name].apply(nominal, draws[name])

    changes: dict[str, Any] = {}
    for name in ("noise_std_c", "v_max_v", "supply_quadratic_per_v"):
        if name in draws:
            changes[name] = max(0.0, value(name, getattr(base, name)))
    if base.model is not None:
        model = base.model
        params = dict(model.params)
        for name in model.structure.param_names:
            if name in draws:
                params[name] = value(name, params[name])
        model = model.replace(params=params)
        if "time_scale" in draws:
            model = model.replace(params=scale_time(model, value("time_scale", 1.0)))
        if "gain" in draws:
            g = value("gain", 1.0)
            model = model.replace(
                params={k: v * g if k in model.structure.b_names else v for k, v in model.params.items()}
            )
        if "ambient_c" in draws:
            model = model.replace(ambient_c=value("ambient_c", model.ambient_c))
        changes["model"] = model
    else:
        net = base.network
        assert net is not None  # a SimConfig has one of the two
        kw = {f.name: getattr(net, f.name) for f in fields(NetworkParams)}
        for name in NETWORK_PARAMETERS:
            if name in draws:
                kw[name] = value(name, kw[name])
        if "time_scale" in draws:  # heat capacities: every time constant x k, same steady state
            k = value("time_scale", 1.0)
            kw["C1_j_per_k"], kw["C2_j_per_k"] = kw["C1_j_per_k"] * k, kw["C2_j_per_k"] * k
        if "gain" in draws:  # conductances and capacities / g: steady rise x g, same time constants
            g = value("gain", 1.0)
            for name in ("C1_j_per_k", "C2_j_per_k", "G12_w_per_k", "G1a_w_per_k", "G2a_w_per_k"):
                kw[name] = kw[name] / g
        if "ambient_c" in draws:
            kw["ambient_c"] = value("ambient_c", kw["ambient_c"])
        network = NetworkParams(**kw)
        changes["network"] = network
        changes["sensor"] = base.sensor.replace(r0_ohm=network.R0_ohm, a_per_c=network.A, b_per_c2=network.B)
    return replace(base, **changes)


@dataclass(frozen=True)
class Batch:
    """The chips of a batch and what was left out.

    Attributes
    ----------
    chips
        One simulated-board configuration per chip that runs.
    parameters
        Per chip, the numbers that make it (JSON-ready).
    rejected
        Draws not run, each ``{"index", "reason", "parameters"}``.
    source
        How the batch was made (JSON-ready).
    """

    chips: tuple[SimConfig, ...]
    parameters: tuple[dict[str, Any], ...]
    rejected: tuple[dict[str, Any], ...] = ()
    source: dict[str, Any] = field(default_factory=dict)


def chip_parameters(config: SimConfig) -> dict[str, Any]:
    """The numbers that make a chip (what ``robustness.json`` records per sample)."""
    out: dict[str, Any] = {
        "noise_std_c": config.noise_std_c,
        "v_max_v": config.v_max_v,
        "supply_quadratic_per_v": config.supply_quadratic_per_v,
        "seed": config.seed,
    }
    if config.model is not None:
        out.update(dict(config.model.params), ambient_c=config.model.ambient_c)
    else:
        assert config.network is not None
        out.update({f.name: getattr(config.network, f.name) for f in fields(NetworkParams)})
    return out


@renamed_kwargs({"v_max": "v_max_v"})
def check_chip(config: SimConfig, v_max_v: float) -> str | None:
    """Why a drawn chip cannot be run (``None`` if it can): unstable, gain <= 0, polynomial not invertible."""
    model = config.model
    if model is None:
        return None  # a network with positive capacities and conductances is stable
    if not np.all(np.isfinite(model.theta)):
        return "non-finite parameter"
    den = model.transfer_function()[1]
    if not np.all(np.real(np.roots(den)) < 0):
        return f"unstable: poles {np.round(np.roots(den), 4).tolist()}"
    dc = model.dc_gain()
    if not (math.isfinite(dc) and dc > 0):
        return f"DC gain {dc:.4g} <= 0"
    _, _, p = model.structure.split(model.theta)
    u_max = v_max_v * v_max_v if model.structure.input == "v2" else v_max_v
    if u_max >= increasing_range([float(c) for c in p]):
        return f"q(u) stops increasing below u = {u_max:.3g} (cannot be inverted up to v_max_v)"
    return None


def batch_from_spread(spec: SpreadSpec, n: int, seed: int) -> Batch:
    """``n`` chips drawn from ``spec`` with ``seed`` (uniform and normal draws from one numpy generator)."""
    return draws_from_spread(spec, n, seed).batch()


def draws_from_spread(spec: SpreadSpec, n: int, seed: int, round_: int = 0, start: int = 0) -> Draws:
    """The draws of ``n`` chips from ``spec`` with ``seed``, made into chips later (:class:`Draws`).

    Parameters
    ----------
    spec
        The spread.
    n
        Draws.
    seed
        The batch's seed.
    round_
        0 for the batch; ``r >= 1`` for the ``r``-th top-up (draws replacing rejected ones), from
        its own generator ``default_rng([seed, r])`` so round 0 is the batch of any size.
    start
        Index of the first draw (top-ups continue after the batch).

    Returns
    -------
    Draws
    """
    rng = np.random.default_rng(seed if round_ == 0 else [seed, round_])
    columns = np.stack([s.draw(rng, n) for s in spec.spreads], axis=1) if spec.spreads else np.zeros((n, 0))
    source = {"kind": "spread", "file": spec.source, "base_plant": spec.base.name, "spreads": spec.describe()}
    return Draws(plant_file_dict(spec.base), spec.spreads, columns, seed, start, source=source)


# -- chips from an identification ----------------------------------------------------------------
@dataclass(frozen=True)
class FittedModel:
    """One model of ``result.json`` with its estimate's covariance.

    Attributes
    ----------
    model
        The identified model (estimated parameters, ambient, sample time).
    names
        Quantities sampled (model parameters, and ``ambient_c`` if estimated).
    mean, covariance
        Their estimate and covariance (``std_i std_j corr_ij``).
    """

    model: HammersteinModel
    names: tuple[str, ...]
    mean: np.ndarray
    covariance: np.ndarray


def load_fitted_model(path: str | Path, name: str | None = None) -> FittedModel:
    """The model ``name`` (default: the selected one) of an identification's ``result.json``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        models = {m["name"]: m for m in data["models"]}
    except FileNotFoundError:
        raise ConfigError(f"{path}: identification result not found") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: not an identification result.json ({exc})") from None
    name = name or data.get("selected")
    if name not in models:
        raise ConfigError(f"{path}: model {name!r} not in the result; it has {', '.join(models)}")
    entry = models[name]
    try:
        structure = Structure(**entry["structure"])
        model = HammersteinModel(
            structure,
            entry["params"],
            ambient_c=entry["ambient_c"],
            dt_s=entry["dt_s"],
            name=name,
            source=str(path),
        )
        corr_names = list(entry["correlation"]["names"])
        corr = np.array(entry["correlation"]["matrix"], dtype=float)
        std = np.array([entry["std_all"][k] for k in corr_names], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: model {name!r}: incomplete entry ({exc})") from None
    wanted = [k for k in (*structure.param_names, "ambient_c") if k in corr_names]
    idx = [corr_names.index(k) for k in wanted]
    cov = (std[:, None] * corr * std[None, :])[np.ix_(idx, idx)]
    mean = np.array([entry["estimated"][k] for k in wanted], dtype=float)
    if not np.all(np.isfinite(cov)):
        raise ConfigError(
            f"{path}: model {name!r}: the covariance is not finite (parameters not identifiable?)"
        )
    return FittedModel(model, tuple(wanted), mean, cov)


def draw_from_covariance(fitted: FittedModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` draws of ``N(mean, covariance)``, shape ``(n, len(names))`` (eigen-factor: PSD-safe)."""
    w, V = np.linalg.eigh(fitted.covariance)
    factor = V * np.sqrt(np.clip(w, 0.0, None))
    return fitted.mean + rng.standard_normal((n, fitted.mean.size)) @ factor.T


def batch_from_identification(
    fitted: FittedModel, n: int, seed: int, base: SimConfig | None = None, spec: SpreadSpec | None = None
) -> Batch:
    """``n`` chips whose models are drawn from the fitted covariance; a spread (ambient, noise ...) on top.

    Parameters
    ----------
    fitted
        The identified model and its covariance.
    n
        Draws.
    seed
        Seed of the draws and of the chips' noise.
    base
        The board around the model (default: the default simulated board).
    spec
        A spread applied on top of each draw (its ``plant`` is the board).

    Returns
    -------
    Batch
    """
    return draws_from_identification(fitted, n, seed, base=base, spec=spec).batch()


def draws_from_identification(
    fitted: FittedModel,
    n: int,
    seed: int,
    base: SimConfig | None = None,
    spec: SpreadSpec | None = None,
    round_: int = 0,
    start: int = 0,
) -> Draws:
    """The draws of :func:`batch_from_identification`, made into chips later (:class:`Draws`).

    Parameters
    ----------
    fitted, n, seed, base, spec
        As in :func:`batch_from_identification`.
    round_, start
        As in :func:`draws_from_spread` (top-ups of rejected draws).

    Returns
    -------
    Draws
    """
    rng = np.random.default_rng(seed if round_ == 0 else [seed, round_])
    board = (spec.base if spec is not None else base) or default_sim_config()
    draws = draw_from_covariance(fitted, n, rng)
    spreads = spec.spreads if spec is not None else ()
    extra = [s.draw(rng, n) for s in spreads]
    columns = np.stack(extra, axis=1) if extra else np.zeros((n, 0))
    source = {
        "kind": "identification",
        "model": fitted.model.name,
        "file": fitted.model.source,
        "sampled": list(fitted.names),
        "spreads": spec.describe() if spec is not None else [],
    }
    # the fitted model travels inside a plant mapping (a SimConfig does not pickle)
    fit_plant = plant_file_dict(board.replace(kind="hammerstein", model=fitted.model, network=None))
    fit = (fit_plant, fitted.model.name, tuple(fitted.names), draws)
    return Draws(plant_file_dict(board), spreads, columns, seed, start, fit=fit, source=source)


@dataclass(frozen=True)
class Draws:
    """A batch's random numbers, made into chips on demand: a slice of it is what a worker gets.

    Drawing the numbers is cheap and keeps the generator's order (the same
    chips as :class:`Batch` of any size); making a chip (its model, the
    checks of :func:`check_chip`) costs about as much as simulating it, so
    it happens where the chip runs, a chunk at a time.

    Attributes
    ----------
    base
        The board around every chip, as a plant mapping (picklable).
    spreads
        The spread entries, one column of ``columns`` each.
    columns
        ``(n, len(spreads))`` deviations (factors or offsets).
    seed
        The batch's seed (each chip's noise seed derives from it and its index).
    start
        Index of row 0.
    fit
        Identification draws: ``(plant mapping with the fitted model, its name, sampled names,
        (n, len(names)) draws)``; ``None`` for a spread.
    source
        How the batch was made (JSON-ready).
    """

    base: dict[str, Any]
    spreads: tuple[Spread, ...]
    columns: np.ndarray
    seed: int
    start: int = 0
    fit: tuple[dict[str, Any], str, tuple[str, ...], np.ndarray] | None = None
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def size(self) -> int:
        """Draws held."""
        return int(self.columns.shape[0])

    def part(self, i0: int, i1: int) -> Draws:
        """Rows ``i0:i1`` (positions in this object) as their own :class:`Draws`."""
        fit = None if self.fit is None else (*self.fit[:3], self.fit[3][i0:i1])
        return replace(self, columns=self.columns[i0:i1], start=self.start + i0, fit=fit)

    def make(self) -> tuple[list[SimConfig], list[dict[str, Any]], list[dict[str, Any]]]:
        """Every draw made into a chip: ``(chips, their parameters with index, rejected draws)``."""
        from ..board.simconfig import sim_config_from_reader

        base = sim_config_from_reader(ConfigReader(self.base, prefix="batch base plant"))
        by_name = {s.name: s for s in self.spreads}
        chips: list[SimConfig] = []
        params: list[dict[str, Any]] = []
        rejected: list[dict[str, Any]] = []
        if self.fit is not None:
            fit_plant, fit_name, names, values = self.fit
            model = sim_config_from_reader(ConfigReader(fit_plant, prefix="fitted model")).model
            assert model is not None
            model = model.replace(name=fit_name)
        for row in range(self.size):
            i = self.start + row
            chip: SimConfig = base
            if self.fit is not None:
                drawn = dict(zip(names, values[row].tolist(), strict=True))
                ambient = drawn.pop("ambient_c", model.ambient_c)
                chip_params = {k: drawn.get(k, v) for k, v in model.params.items()}
                try:
                    fitted = model.replace(params=chip_params, ambient_c=ambient, dt_s=base.dt_s)
                except ConfigError as exc:
                    rejected.append(
                        {"index": i, "reason": str(exc), "parameters": {**chip_params, "ambient_c": ambient}}
                    )
                    continue
                chip = base.replace(kind="hammerstein", model=fitted, network=None)
            if self.spreads:
                row_draws = {s.name: float(self.columns[row, j]) for j, s in enumerate(self.spreads)}
                chip = _apply(chip, row_draws, by_name)
            name = f"{fit_name}_draw{i}" if self.fit is not None else f"{base.name}_chip{i}"
            chip = chip.replace(seed=chip_seed(self.seed, i), name=name)
            _admit(chip, i, chips, params, rejected)
        return chips, params, rejected

    def batch(self) -> Batch:
        """All chips made here, as a :class:`Batch`."""
        chips, params, rejected = self.make()
        return Batch(tuple(chips), tuple(params), tuple(rejected), self.source)


def _admit(chip: SimConfig, index: int, chips: list, params: list, rejected: list) -> None:
    """Add draw ``index`` to the chips that run, or to the rejected ones with its reason."""
    reason = check_chip(chip, chip.v_max_v)
    if reason is None:
        chips.append(chip)
        params.append({"index": index, **chip_parameters(chip)})
    else:
        rejected.append({"index": index, "reason": reason, "parameters": chip_parameters(chip)})

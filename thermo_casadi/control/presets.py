"""Named controllers: what ``--controller NAME`` and the GUI's choice mean.

``default``
    ``model_following``: reference filter + model-inverse feedforward +
    linearizing PI with conditional anti-windup, compensating the loop's
    one-sample delay (meets the PCR targets). On an ``input: power`` model the
    reference is faster (:data:`POWER_REFERENCE_TAU_S`).
``paper``
    The paper's linearizing PI with conditional integration (Fig. 10),
    as published: it assumes the output acts at once.
``paper_no_antiwindup``
    The same without anti-windup (Fig. 11).
``linear_pi``
    A linear PI on the voltage tuned at 55 C (Fig. 12).

:func:`law_from_gains` is the one function that turns a preset and gains
into a law, for ``run --controller gains.json`` and for ``codegen --gains``
alike: the loop delay, the anti-windup, the reference and the integral's
discretisation are decided there, so the two build the same law.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from ..deprecation import renamed_kwargs
from ..errors import ConfigError
from ..model import HammersteinModel
from .law import ControlLaw, ControllerOptions, Gains, build_controller

PRESETS: dict[str, ControllerOptions] = {
    "default": ControllerOptions(
        kind="model_following", anti_windup="conditional", delay_samples=1, name="thermo_default"
    ),
    "paper": ControllerOptions(kind="linearizing", anti_windup="conditional", name="thermo_paper"),
    "paper_no_antiwindup": ControllerOptions(kind="linearizing", anti_windup="none", name="thermo_paper_naw"),
    "linear_pi": ControllerOptions(kind="linear_v", operating_point_c=55.0, name="thermo_linear_pi"),
}
CONTROLLER_NAMES: tuple[str, ...] = tuple(PRESETS)
#: ``default`` on an ``input: power`` model: the exact inversion lets the reference be ~3x faster
#: than the v^2 default's 0.1 s without overshoot (on chip_network.yaml: 55 -> 72 C settles in
#: 1.25x its minimum time instead of 2.5x, true overshoot 0.14 C; docs/control.md)
POWER_REFERENCE_TAU_S = 0.03


def preset_options(name: str, /, **overrides: Any) -> ControllerOptions:
    """The options of a named controller, with ``overrides`` applied.

    Raises
    ------
    ConfigError
        For an unknown name (listing the known ones).
    """
    if name not in PRESETS:
        raise ConfigError(f"controller = {name!r}: expected one of {', '.join(CONTROLLER_NAMES)}")
    return replace(PRESETS[name], **overrides) if overrides else PRESETS[name]


@renamed_kwargs({"v_max": "v_max_v"})
def build_named(
    name: str,
    /,
    model: HammersteinModel,
    gains: Gains | Mapping[str, float],
    v_max_v: float,
    **overrides: Any,
) -> ControlLaw:
    """Build the named controller for ``model`` (see the module docstring).

    Parameters
    ----------
    name
        ``default``, ``paper``, ``paper_no_antiwindup`` or ``linear_pi``.
    model
        The model the law uses.
    gains
        PI gains.
    v_max_v
        Heater limit in V.
    **overrides
        :class:`~thermo_casadi.control.law.ControllerOptions` fields to change.

    Returns
    -------
    ControlLaw
    """
    if name == "default" and model.structure.input == "power" and "reference_tau_s" not in overrides:
        overrides = {**overrides, "reference_tau_s": POWER_REFERENCE_TAU_S}
    return build_controller(model, gains, v_max_v, preset_options(name, **overrides))


#: The preset a bare ``kind`` (codegen's config key, the old ``--kind``) stands for.
PRESET_OF_KIND = {"model_following": "default", "linearizing": "paper", "linear_v": "linear_pi"}


def law_from_gains(
    preset: str,
    /,
    model: HammersteinModel,
    gains: Mapping[str, Any],
    v_max_v: float,
    **overrides: Any,
) -> ControlLaw:
    """The law of preset ``name`` with the gains of a ``gains.json`` (``kc``, ``ti_s``, ``discretisation``).

    ``run`` and ``codegen`` both build through here, so the same gains give
    the same law (delay, anti-windup, reference, integral discretisation).

    Parameters
    ----------
    preset
        A preset of :data:`PRESETS`.
    model
        The model the law uses.
    gains
        The gains mapping; its ``discretisation`` (how they were tuned) and
        ``reference_tau_s`` (the reference filter they are meant with, when
        the tune config named one) are used unless ``overrides`` gives them.
    v_max_v
        Heater limit in V.
    **overrides
        :class:`~thermo_casadi.control.law.ControllerOptions` fields the user set explicitly.

    Returns
    -------
    ControlLaw
    """
    # what the gains were tuned with travels with them (a TCLab's reference is minutes, a chip's 0.1 s)
    for key in ("discretisation", "reference_tau_s"):
        if key in gains and key not in overrides:
            overrides = {**overrides, key: gains[key]}
    return build_named(preset, model, Gains(float(gains["kc"]), float(gains["ti_s"])), v_max_v, **overrides)

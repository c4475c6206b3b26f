"""Turning "which controller" into a compiled law the loop can run.

A user names a controller in one of three ways, and each ends in the same
place — the law generated as C, compiled, loaded through ctypes and wrapped in
a :class:`~thermo_casadi.runtime.controllers.LoopController`:

* a preset name (``default``, ``paper``, ``paper_no_antiwindup``,
  ``linear_pi``) with a model and gains;
* a ``gains.json`` from ``thermo-casadi tune`` (its model and gains);
* a folder written by ``thermo-casadi codegen`` (``codegen.json`` + library).

If no C compiler is available the ``casadi.Function`` runs instead, and this
is announced (a ``RuntimeWarning`` and the ``backend`` recorded in run.yaml).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import ConfigReader
from ..control.checks import check_closed_loop, check_model_for_control, simulate_check
from ..control.codegen import build_and_load, load_controller
from ..control.gainsfile import read_gains_json
from ..control.law import Controller, ControllerOptions, Gains, build_controller
from ..control.presets import CONTROLLER_NAMES, build_named
from ..control.tuning import TuneOptions, tune_itse
from ..errors import CodegenError, ConfigError
from ..model import HammersteinModel, default_model, model_from_reader
from .controllers import LoopController

#: Every ``--law``: the PI presets, and the model predictive controller.
LAWS: tuple[str, ...] = (*CONTROLLER_NAMES, "mpc")


@dataclass(frozen=True)
class PreparedController:
    """A loop-ready controller and where it came from (for run.yaml)."""

    loop_controller: LoopController
    description: dict[str, Any]


def paper_tuned_gains(model: HammersteinModel) -> Gains:
    """ITSE gains for ``model`` with the paper's settings (tau 0.2 s, horizon 1.25 s)."""
    result = tune_itse(model, TuneOptions(dt_s=model.dt_s))
    return Gains(result.kc, result.ti_s)


def compile_prepared(
    controller: Controller, workdir: Path, label: str, source: dict[str, Any]
) -> PreparedController:
    """Generate, compile and load ``controller`` (announced fallback without a compiler)."""
    try:
        law, manifest = build_and_load(controller, workdir, extra={"source": source})
        backend = "compiled C (ctypes)"
    except CodegenError as exc:
        from ..control.codegen import announce_fallback

        law, manifest = announce_fallback(controller, str(exc)), {}
        backend = "casadi.Function (no C compiler)"
    assert law is not None  # build_and_load compiles (compile=True) or raises
    description = {
        "name": label,
        "kind": controller.options.kind,
        "anti_windup": controller.options.anti_windup,
        "delay_samples": controller.options.delay_samples,
        "gains": {"kc": controller.gains.kc, "ti_s": controller.gains.ti_s},
        "v_max_v": controller.v_max,
        "model": controller.model.to_dict(),
        "backend": backend,
        "codegen_dir": str(workdir) if manifest else None,
        **source,
    }
    return PreparedController(LoopController(law, controller, label), description)


def prepare_controller(
    spec: str | Path | None,
    workdir: str | Path,
    *,
    law: str = "default",
    model: HammersteinModel | None = None,
    v_max: float = 3.5,
    force: bool = False,
) -> PreparedController:
    """Build, generate, compile and load the controller a user asked for.

    The model must be stable (:func:`~thermo_casadi.control.checks.check_model_for_control`)
    and gains from a file must give a closed loop on it that overshoots by no
    more than half a step and calms down
    (:func:`~thermo_casadi.control.checks.check_closed_loop`) unless ``force``.

    Parameters
    ----------
    spec
        ``None`` (tune ``model`` with the paper's ITSE settings), a
        ``gains.json`` path, or a codegen folder.
    workdir
        Folder for the generated C and library.
    law
        Preset name (see :mod:`thermo_casadi.control.presets`); ignored for a codegen folder.
    model
        Model for the law (default: the model in ``gains.json``, else paper model 4).
    v_max
        Heater limit in V (the board's).
    force
        Run gains that fail the closed-loop check (``run --force``).

    Raises
    ------
    ConfigError
        Unknown preset, unreadable gains file or codegen folder, an unstable
        model, gains refused by the closed-loop check.
    """
    if law not in LAWS:
        raise ConfigError(f"controller = {law!r}: expected one of {', '.join(LAWS)}")
    workdir = Path(workdir)
    if spec is not None and Path(spec).is_dir():
        return _from_codegen_dir(Path(spec), force)
    if law == "mpc":
        return _mpc(spec, workdir, model, v_max)
    if spec is not None:
        gains, gains_model = read_gains(Path(spec))
        check_model_for_control(model or gains_model or default_model(), "" if model else str(spec))
        model = model or gains_model or default_model()
        source = {"gains_file": str(spec)}
    else:
        model = model or default_model()
        check_model_for_control(model)
        gains = paper_tuned_gains(model)
        source = {"gains_file": None, "tuned": "ITSE, tau 0.2 s, horizon 1.25 s, integral before output"}
    controller = build_named(law, model, gains, v_max)
    if spec is not None:
        source["closed_loop_check"] = _loop_check(controller, str(spec), force)
    return compile_prepared(controller, workdir, law, source)


def _loop_check(controller: Controller, where: str, force: bool) -> dict[str, Any]:
    """The closed-loop check of gains from a file; ``force`` records a failure instead of raising."""
    try:
        check = check_closed_loop(controller, where)
    except ConfigError as exc:
        if not force:
            raise
        warnings.warn(f"{exc} -- running anyway (--force)", RuntimeWarning, stacklevel=3)
        check = simulate_check(controller)
    return {
        "worst_overshoot_fraction": check.worst_overshoot_fraction,
        "worst_step_c": list(check.worst_step),
        "settled": check.settled,
        "passed": check.ok,
        "forced": force and not check.ok,
    }


def _mpc(
    spec: str | Path | None, workdir: Path, model: HammersteinModel | None, v_max: float
) -> PreparedController:
    """The model predictive controller on ``model`` (or the one in ``gains.json``), QP compiled to C."""
    from ..mpc.controller import MpcController
    from ..mpc.settings import MpcSettings

    where = ""
    if model is None and spec is not None:
        _, model = read_gains(Path(spec))
        where = str(spec)
    model = model or default_model()
    check_model_for_control(model, where)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        mpc = MpcController(
            model,
            MpcSettings(v_max=v_max),
            codegen_dir=workdir / "mpc",
            on_notice=lambda msg: warnings.warn(msg, RuntimeWarning, stacklevel=2),
        )
    description = {"name": "mpc", "kind": "mpc", **mpc.describe()}
    return PreparedController(mpc, description)  # type: ignore[arg-type]


def read_gains(path: Path) -> tuple[Gains, HammersteinModel | None]:
    """``(gains, model or None)`` from a ``gains.json`` written by ``thermo-casadi tune``."""
    data, model = read_gains_json(path)
    return Gains(float(data["kc"]), float(data["ti_s"])), model


def _from_codegen_dir(folder: Path, force: bool = False) -> PreparedController:
    """Load a codegen folder and rebuild the controller it was generated from."""
    manifest_path = folder / "codegen.json"
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        model = model_from_reader(ConfigReader(manifest["model"], source=manifest_path, prefix="model"))
        options = ControllerOptions(**{k: v for k, v in manifest["options"].items()})
        gains = Gains(manifest["gains"]["kc"], manifest["gains"]["ti_s"])
        v_max = float(manifest["v_max_v"])
    except FileNotFoundError:
        raise ConfigError(
            f"{folder}: not a codegen folder (no codegen.json; run thermo-casadi codegen)"
        ) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{manifest_path}: incomplete or unreadable ({exc})") from None
    # the rebuilt controller gives the layout (kind, parameter and state names, model); the
    # numbers the library runs with are the manifest's (linear_v's gains there are already in V/C)
    check_model_for_control(model, str(manifest_path))
    controller = build_controller(model, gains, v_max, options)
    loop_check = _loop_check(controller, str(manifest_path), force)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        law = load_controller(folder, fallback=controller)
    backend = "compiled C (ctypes)" if getattr(law, "backend", "") == "compiled" else "casadi.Function"
    description = {
        "name": options.name,
        "kind": options.kind,
        "anti_windup": options.anti_windup,
        "delay_samples": options.delay_samples,
        "gains": manifest["gains"],
        "v_max_v": v_max,
        "model": manifest["model"],
        "backend": backend,
        "codegen_dir": str(folder),
        "closed_loop_check": loop_check,
    }
    loop = LoopController(law, controller, options.name, params=manifest.get("params"))
    return PreparedController(loop, description)

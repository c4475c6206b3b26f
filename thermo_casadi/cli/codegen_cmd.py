"""``thermo-casadi codegen [CONFIG] --out DIR``: the controller as C source, header and shared library."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from . import values
from .choices import ANTI_WINDUPS, KINDS, PARAMETER_MODES, PI_PRESETS
from .options import DeprecatedFlag

CODEGEN_KEYS = (
    "gains",
    "model",
    "v_max_v",
    "kind",
    "anti_windup",
    "tracking_time_s",
    "operating_point_c",
    "reference_tau_s",
    "parameters",
    "name",
    "compiler",
)
#: The paper's gains (model 4, tau 0.2 s), used when no gains file is given.
PAPER_GAINS = {"kc": 0.2107, "ti_s": 0.2242, "discretisation": "before"}
DEFAULT_V_MAX = 3.5


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``codegen`` command."""
    p = sub.add_parser(
        "codegen",
        help="generate the controller's C code and compile it into a shared library",
        description="Generate C source + header of the controller law with CasADi, compile it with the "
        "system C compiler, load it through ctypes and check it against the casadi.Function. "
        "Options on the command line override the config file.",
    )
    p.add_argument(
        "config", nargs="?", type=Path, help="codegen YAML (keys: " + ", ".join(CODEGEN_KEYS) + ")"
    )
    p.add_argument(
        "--out", type=values.folder, default=Path("out/codegen"), help="output folder (default out/codegen)"
    )
    p.add_argument(
        "--gains", type=Path, help="gains.json from thermo-casadi tune (default: the paper's gains)"
    )
    p.add_argument(
        "--model", type=Path, help="model YAML (default: the model in gains.json, else paper model 4)"
    )
    p.add_argument(
        "--v-max",
        type=values.positive_volts,
        help=f"heater limit in the model's input unit: V (default {DEFAULT_V_MAX}); %% on a TCLab (100)",
    )
    p.add_argument(
        "--controller",
        choices=PI_PRESETS,
        help="a PI preset: default (model_following with the loop-delay compensation), paper "
        "(linearizing), paper_no_antiwindup, linear_pi (linear_v); the options below override it "
        "(without: model_following, conditional anti-windup, name thermo_pi, or the config's kind)",
    )
    p.add_argument(
        "--kind", choices=KINDS, action=DeprecatedFlag, new="--controller NAME", help=argparse.SUPPRESS
    )
    p.add_argument(
        "--reference-tau",
        type=values.positive_seconds,
        help="model_following: reference time constant in s (0.1)",
    )
    p.add_argument(
        "--anti-windup", choices=ANTI_WINDUPS, help="conditional (default), back_calculation, none"
    )
    p.add_argument(
        "--tracking-time",
        type=values.positive_seconds,
        help="back-calculation time constant in s (default ti)",
    )
    p.add_argument(
        "--operating-point", type=values.celsius, help="linear_v: temperature the gains are converted at"
    )
    p.add_argument("--parameters", choices=PARAMETER_MODES, help="passed (default) or baked into the code")
    p.add_argument("--name", help="C function name / symbol prefix (default thermo_pi)")
    p.add_argument("--compiler", help="C compiler command (default $CC, cc, gcc)")
    p.add_argument("--no-compile", action="store_true", help="only write the C source and header")
    p.set_defaults(func=run, kind=None)


def run(args: argparse.Namespace) -> int:
    """Generate, compile, load and self-check; write the files and ``codegen.json``."""
    from ..config import ConfigReader
    from ..control.codegen import build_and_load
    from ..control.gainsfile import read_gains_json
    from ..control.law import KINDS
    from ..control.presets import PRESET_OF_KIND, law_from_gains
    from ..model import default_model, load_model

    reader = ConfigReader.from_file(args.config, "codegen") if args.config else ConfigReader({}, source=None)
    reader.check_keys(CODEGEN_KEYS)
    gains_path = args.gains or reader.path("gains", None)
    gains_data, gains_model = read_gains_json(gains_path) if gains_path else (PAPER_GAINS, None)
    model_path = args.model or reader.path("model", None)
    model = load_model(model_path) if model_path else (gains_model or default_model())
    from ..control.checks import check_model_for_control

    check_model_for_control(model, str(model_path or gains_path or ""))
    if "dt_s" in gains_data and abs(float(gains_data["dt_s"]) - model.dt_s) > 1e-12:
        model = model.replace(dt_s=float(gains_data["dt_s"]))  # run at the sample time that was tuned
    v_max_v = (
        args.v_max
        if args.v_max is not None
        else reader.number("v_max_v", DEFAULT_V_MAX, minimum=0, exclusive_minimum=True)
    )
    # run --controller gains.json builds through the same function: same preset -> same law
    kind = args.kind or (reader.choice("kind", KINDS) if reader.has("kind") else None)
    preset_name = args.controller or PRESET_OF_KIND[kind or "model_following"]
    overrides = _explicit_options(args, reader, kind)
    if "name" not in overrides and not args.controller:
        overrides["name"] = "thermo_pi"  # the C prefix codegen has always used without a preset
    controller = law_from_gains(preset_name, model, gains_data, v_max_v, **overrides)
    fields = vars(controller.options)
    compiler = args.compiler or (reader.string("compiler") if reader.has("compiler") else None)
    extra = {
        "gains_file": str(gains_path) if gains_path else None,
        "model_file": str(model_path) if model_path else None,
        "preset": preset_name,
    }
    compiled, manifest = build_and_load(
        controller, args.out, compiler=compiler, compile=not args.no_compile, extra=extra
    )
    out: Path = args.out
    g = controller.gains
    print(
        f"controller {controller.name} (preset {preset_name}): {fields['kind']}, anti-windup "
        f"{fields['anti_windup']}, loop delay {fields['delay_samples']} sample(s), integral "
        f"{fields['discretisation']}, v_max_v {v_max_v:g} {model.input_unit}, kc {g.kc:.4g}, "
        f"ti {g.ti_s:.4g} s, parameters "
        f"{fields['parameters']} ({controller.params.size} values), model {model.name}, dt {model.dt_s:g} s"
    )
    files = [out / manifest["c_file"], out / manifest["h_file"]]
    if compiled is not None:
        files.append(out / manifest["library"])
        print(
            f"  compiled in {manifest['wall_s']['compile']:.2f} s; |C - casadi| <= "
            f"{manifest['check']['max_abs_difference']:.1e} on {manifest['check']['n_samples']} random inputs"
        )
        compiled.close()
    print("wrote " + ", ".join(map(str, [*files, out / "codegen.json"])))
    return 0


def _explicit_options(args: argparse.Namespace, reader: Any, kind: str | None) -> dict[str, Any]:
    """The ControllerOptions fields given on the command line or in the config (they override the preset)."""
    from ..control.law import ANTI_WINDUPS, PARAMETER_MODES

    given: dict[str, Any] = {}
    if kind is not None and args.controller:
        given["kind"] = kind
    if args.anti_windup or reader.has("anti_windup"):
        given["anti_windup"] = args.anti_windup or reader.choice("anti_windup", ANTI_WINDUPS)
    if args.tracking_time is not None or reader.has("tracking_time_s"):
        given["tracking_time_s"] = (
            args.tracking_time
            if args.tracking_time is not None
            else reader.number("tracking_time_s", minimum=0, exclusive_minimum=True)
        )
    if args.operating_point is not None or reader.has("operating_point_c"):
        given["operating_point_c"] = (
            args.operating_point if args.operating_point is not None else reader.number("operating_point_c")
        )
    if args.reference_tau is not None or reader.has("reference_tau_s"):
        given["reference_tau_s"] = (
            args.reference_tau
            if args.reference_tau is not None
            else reader.number("reference_tau_s", minimum=0, exclusive_minimum=True)
        )
    if args.parameters or reader.has("parameters"):
        given["parameters"] = args.parameters or reader.choice("parameters", PARAMETER_MODES)
    if args.name or reader.has("name"):
        given["name"] = args.name or reader.string("name")
    return given

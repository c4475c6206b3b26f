"""``thermo-casadi model show|step``: look at a model."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only: the modules load when the command runs
    from ..model import HammersteinModel


from ..errors import ConfigError
from . import values
from .codegen_cmd import DEFAULT_V_MAX


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``model`` command group."""
    parser = sub.add_parser(
        "model",
        help="show a model or simulate a voltage step",
        description="Look at a Hammerstein model (default: paper model 4).",
    )
    msub = parser.add_subparsers(dest="model_command", metavar="ACTION")
    msub.required = True

    show = msub.add_parser(
        "show",
        help="print structure, parameters, poles, zeros, DC gain",
        description="Print a model's structure, parameters and its poles, zeros, DC gain and modes.",
    )
    show.add_argument("file", nargs="?", type=Path, help="model YAML (default: paper model 4)")
    show.add_argument("--json", action="store_true", help="print the summary as JSON instead")
    show.set_defaults(func=_show)

    step = msub.add_parser(
        "step",
        help="simulate a voltage step, write CSV + PNG + JSON",
        description="Simulate a heater-voltage step from the steady state "
        "of the first voltage (paper Fig. 4 style).",
    )
    step.add_argument("file", nargs="?", type=Path, help="model YAML (default: paper model 4)")
    step.add_argument(
        "--volts",
        nargs=2,
        type=values.number(0.0, unit="V"),
        metavar=("V0", "V1"),
        default=(2.25, 3.0),
        help="voltage before and after the step (default: 2.25 3.0, i.e. "
        "from about 67.9 C on model 4 as in the paper)",
    )
    step.add_argument(
        "--v-max",
        type=values.positive_volts,
        default=DEFAULT_V_MAX,
        help=f"heater limit in V ({DEFAULT_V_MAX:g})",
    )
    step.add_argument(
        "--duration", type=values.positive_seconds, default=20.0, help="simulated time in s (20)"
    )
    step.add_argument("--step-at", type=values.seconds, default=2.0, help="time of the step in s (2)")
    step.add_argument(
        "--out",
        type=values.folder,
        default=Path("out/model_step"),
        help="output folder (default: out/model_step)",
    )
    step.set_defaults(func=_step)


def resolve_model(path: Path | None) -> HammersteinModel:
    """The model in ``path``, or the default (paper model 4) when ``None``."""
    from ..model import default_model, load_model

    return default_model() if path is None else load_model(path)


def model_summary(model: HammersteinModel) -> dict[str, Any]:
    """Machine-readable description: structure, parameters and linear-part numbers."""
    poles, residues = model.modes()
    return {
        "name": model.name,
        "source": model.source,
        "structure": model.structure.to_dict(),
        "params": dict(model.params),
        "ambient_c": model.ambient_c,
        "dt_s": model.dt_s,
        **({"input_channel": dict(model.input_channel)} if model.input_channel else {}),
        "delay_samples": model.structure.delay_samples,
        "delay_s": model.structure.delay_samples * model.dt_s,
        "poles_per_s": [complex(p) for p in poles],
        "zeros_per_s": [complex(z) for z in model.zeros()],
        "dc_gain_c_per_q": model.dc_gain(),
        "stable": bool(all(complex(p).real < 0 for p in poles)),
        "modes": [
            {"pole_per_s": complex(p), "residue": complex(r), "dc_share_c_per_q": complex(-r / p)}
            for p, r in zip(poles, residues, strict=True)
        ],
    }


def _fmt(z: complex) -> str:
    z = complex(z)
    return f"{z.real:.4g}" if abs(z.imag) < 1e-12 else f"{z.real:.4g}{z.imag:+.4g}j"


def _jsonable(summary: dict[str, Any]) -> dict[str, Any]:
    from ..serialize import to_plain

    def conv(x: Any) -> Any:
        if isinstance(x, complex):
            return x.real if abs(x.imag) < 1e-12 else [x.real, x.imag]
        if isinstance(x, dict):
            return {k: conv(v) for k, v in x.items()}
        if isinstance(x, list):
            return [conv(v) for v in x]
        return x

    return to_plain(conv(summary))


def _show(args: argparse.Namespace) -> int:
    from ..control.checks import check_model_for_control

    model = resolve_model(args.file)
    summary = model_summary(model)
    if args.json:
        print(json.dumps(_jsonable(summary), indent=2))
        check_model_for_control(model, str(args.file or ""))  # shown, then refused for control: exit 2
        return 0
    s = model.structure
    print(f"model      {model.name}")
    if model.source:
        print(f"source     {model.source}")
    extra = f", zeros={s.zeros}" if 0 < s.zeros < s.n - 1 else ""
    extra += ", poles=real" if s.poles == "real" else ""
    print(
        f"structure  n={s.n}, m={s.m}, input={s.input}, zero={str(s.zero).lower()}{extra}, "
        f"delay={s.delay_samples:g}"
    )
    if s.delay_samples:
        d = s.delay_samples
        print(f"dead time  {d:g} samples = {d * model.dt_s:g} s (input to output)")
    if model.input_channel:  # a DAQ model (voltage_v in V) shows as it always did
        print(f"input      {model.input_channel['column']} ({model.input_unit}), the record it was made with")
    print(f"ambient    {model.ambient_c:g} C    dt {model.dt_s:g} s")
    print("params     " + ", ".join(f"{k}={v:.6g}" for k, v in model.params.items()))
    num, den = model.transfer_function()
    print(
        f"G(s)       ({' '.join(f'{c:+.5g}' for c in num)}) / ({' '.join(f'{c:+.5g}' for c in den)})"
        "   [highest power of s first]"
    )
    print("poles      " + ", ".join(_fmt(p) for p in summary["poles_per_s"]) + "  1/s")
    zeros = summary["zeros_per_s"]
    print(
        "zeros      " + (", ".join(_fmt(z) for z in zeros) if zeros else "none") + ("  1/s" if zeros else "")
    )
    unit = f"C/{model.input_unit}^2" if s.input == "v2" else f"C/{model.input_unit}"
    print(f"DC gain    {model.dc_gain():.5g} {unit} (of q)")
    for mode in summary["modes"]:
        p = complex(mode["pole_per_s"])
        tau = f"tau {-1 / p.real:.3g} s" if p.real < 0 else "UNSTABLE: grows without bound"
        share = _fmt(mode["dc_share_c_per_q"])
        print(f"mode       pole {_fmt(p)} 1/s ({tau}): {share} {unit} of the DC gain")
    check_model_for_control(model, str(args.file or ""))  # an unstable model is shown, then refused: exit 2
    print("stable     yes (all poles negative)")
    return 0


def _step(args: argparse.Namespace) -> int:
    import numpy as np

    from ..dataset import Dataset, write_dataset
    from ..serialize import write_json

    model = resolve_model(args.file)
    v0, v1 = args.volts
    for v in (v0, v1):
        if v > args.v_max:
            raise ConfigError(
                f"--volts {v0:g} {v1:g}: {v:g} V is above the heater limit --v-max {args.v_max:g} V"
            )
    if args.step_at >= args.duration:
        raise ConfigError(
            f"--step-at {args.step_at:g}: expected before the end, --duration {args.duration:g} s"
        )
    res = model.step_response(v0, v1, args.duration, step_at_s=args.step_at)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    write_dataset(
        Dataset(
            res.t_s,
            res.voltage_v,
            res.temperature_c,
            columns={"q": res.q},
            meta={
                "kind": "model_step",
                "model": model.name,
                "dt_s": model.dt_s,
                "v0_v": v0,
                "v1_v": v1,
                "step_at_s": args.step_at,
            },
        ),
        out / "step.csv",
    )
    k = int(np.argmax(res.voltage_v != v0)) if np.any(res.voltage_v != v0) else 0
    y = res.temperature_c
    y_final = model.steady_temperature(v1)
    one_s = min(len(y) - 1, k + round(1.0 / model.dt_s))
    summary = {
        "model": model.name,
        "v0_v": v0,
        "v1_v": v1,
        "step_at_s": float(res.t_s[k]),
        "initial_c": float(y[k]),
        "steady_final_c": y_final,
        "after_1s_c": float(y[one_s]),
        "end_c": float(y[-1]),
        "share_reached_after_1s": float((y[one_s] - y[k]) / (y_final - y[k])) if y_final != y[k] else None,
    }
    write_json(out / "step.json", summary)
    _plot_step(model, res, out / "step.png")
    print(
        f"step {v0:g} V -> {v1:g} V on {model.name}: {y[k]:.2f} C -> {y[one_s]:.2f} C after 1 s, "
        f"steady {y_final:.2f} C"
    )
    print(f"wrote {out / 'step.csv'}, {out / 'step.png'}, {out / 'step.json'}")
    return 0


def _plot_step(model: HammersteinModel, res: Any, path: Path) -> None:
    from ..plotting import new_figure, save_figure

    fig, (ax_v, ax_t) = new_figure(2, 1, width=8, height=6)
    ax_v.step(res.t_s, res.voltage_v, where="post", color="tab:red", label="heater voltage v")
    ax_v.set_ylabel("voltage v (V)")
    ax_v.set_title(f"(a) step input — {model.name}")
    ax_v.legend(loc="lower right")
    ax_t.plot(res.t_s, res.temperature_c, color="tab:blue", label="model temperature y")
    ax_t.axhline(
        model.steady_temperature(res.voltage_v[-1]), color="grey", ls="--", lw=1, label="final steady state"
    )
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("temperature (°C)")
    ax_t.set_title("(b) temperature: fast jump from the zero, then the slow mode")
    ax_t.legend(loc="lower right")
    save_figure(fig, path)

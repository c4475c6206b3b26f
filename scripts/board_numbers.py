"""The numbers docs/board.md derives from the board's defaults and plant files, as JSON.

* the default calibration: ADC codes per degree at 25 C, the readable window
  in ohm and in C;
* the refusal of a 46-ohm film on the default front end (the message, verbatim);
* ``configs/plants/chip_network.yaml``: small-signal poles, zero and DC gain
  with the fan on and off, the gain per V^2 and the temperature at 3.5 V, the
  voltage that holds 95 C, the temperature at its supply limit; paper model 4's
  temperature at 3.5 V for comparison.

    python scripts/board_numbers.py
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import yaml

from thermo_casadi.board.calibration import Calibration
from thermo_casadi.board.simconfig import load_sim_config
from thermo_casadi.errors import ConfigError
from thermo_casadi.model import default_model

REPO = Path(__file__).resolve().parents[1]
NETWORK = REPO / "configs" / "plants" / "chip_network.yaml"


def calibration_numbers() -> dict:
    cal = Calibration()
    lo_ohm = cal.amp_offset_v / cal.sense_current_a
    hi_ohm = (cal.amp_offset_v + cal.adc_vref_v / cal.amp_gain) / cal.sense_current_a
    per_c = cal.celsius_to_code(25.5) - cal.celsius_to_code(24.5)
    return {
        "codes_per_c": per_c,
        "c_per_code": 1.0 / per_c,
        "window_ohm": [lo_ohm, hi_ohm],
        "window_c": [cal.code_to_celsius(1), cal.code_to_celsius(cal.adc_max - 1)],
    }


def film46_message() -> str:
    """The error a 46-ohm film on the default front end gets when its plant file is loaded."""
    data = yaml.safe_load(NETWORK.read_text())
    data["R0_ohm"] = 46.0
    data.pop("sensor", None)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "film46.yaml"
        path.write_text(yaml.safe_dump(data))
        try:
            load_sim_config(path)
        except ConfigError as exc:
            return str(exc).replace(str(path), "film46.yaml")
    raise RuntimeError("a 46-ohm film was accepted on the default front end")


def voltage_for(net, t_c: float, fan_on: bool = True) -> float:
    lo, hi = 0.0, 20.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if net.steady_temperature(mid, fan_on) < t_c else (lo, mid)
    return 0.5 * (lo + hi)


def network_numbers() -> dict:
    cfg = load_sim_config(NETWORK)
    net = cfg.network
    r_amb = float(net.resistance(net.ambient_c))
    out: dict = {"v_max_v": cfg.v_max_v}
    for fan in (True, False):
        num, den = net.transfer_function(fan)
        out["fan_on" if fan else "fan_off"] = {
            "poles_per_s": sorted(float(p.real) for p in np.roots(den)),
            "zero_per_s": float(np.roots(num)[0].real),
            "dc_gain_c_per_v2": float(num[-1] / den[-1] / r_amb),
        }
    hot = net.steady_temperature(3.5, True)
    out["at_3v5"] = {"temperature_c": hot, "gain_c_per_v2": (hot - net.ambient_c) / 3.5**2}
    out["volts_for_95c"] = voltage_for(net, 95.0)
    out["temperature_at_v_max_c"] = net.steady_temperature(cfg.v_max_v, True)
    m4 = default_model()
    u = 3.5**2
    q = u + sum(m4.params.get(f"p{i}", 0.0) * u ** (i + 1) for i in range(1, 4))
    out["model4_at_3v5_c"] = m4.ambient_c + m4.dc_gain() * q
    return out


def main() -> None:
    print(
        json.dumps(
            {"calibration": calibration_numbers(), "film46": film46_message(), "network": network_numbers()},
            indent=1,
        )
    )


if __name__ == "__main__":
    main()

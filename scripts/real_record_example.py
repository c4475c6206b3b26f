"""Write the "real records" example of docs/identification.md: a record as an Arduino board logs it.

A heater driven by PWM codes (0 or 200 of 255: a two-level input), a
thermistor read in degF, a 3-sample transport delay, a loop whose steps
jitter between 0.985 and 1.015 s, and a log that starts while the plate is
still heating up. The columns are the board's own (``time_s;pwm;temp_F``),
semicolon-separated, with no sidecar. Then run

    thermo-casadi identify --data out/real_record/arduino.csv --time-column time_s \\
        --input-column pwm --output-column temp_F --input-unit PWM --output-unit degF

    python scripts/real_record_example.py [--out out/real_record] [--seed 7]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from thermo_casadi.identify.synthetic import irregular_record
from thermo_casadi.model import HammersteinModel, Structure

#: The plate in the board's units: degF per PWM code, two lags (~4 s, ~25 s), 3 samples of delay.
PLATE = HammersteinModel(
    Structure(n=2, m=1, input="v", zero=False, delay=3),
    {"a1": 0.25, "a2": 0.01, "b2": 0.0036},
    ambient_c=71.6,  # degF here: the model's baseline is in the record's output unit
    dt_s=1.0,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/real_record"))
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    holds = rng.integers(8, 40, 200)
    levels = np.concatenate([np.full(h, 200.0 if i % 2 else 0.0) for i, h in enumerate(holds)])
    v = np.r_[0.0, np.full(60, 200.0), levels][:1040]  # heat-up from cold, then the two-level test
    steps = 1.0 + rng.uniform(-0.015, 0.015, v.size)
    rec = irregular_record(PLATE, v, steps, noise_std_c=0.09, seed=args.seed, skip=40)  # noise 0.09 degF
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "arduino.csv"
    with path.open("w", encoding="utf-8") as fh:
        fh.write("time_s;pwm;temp_F\n")
        for t, p, y in zip(rec.t_s, rec.voltage_v, rec.temperature_c, strict=True):
            fh.write(f"{t:.3f};{p:.0f};{y:.2f}\n")
    print(f"wrote {path}: {len(rec)} samples; truth {PLATE.structure.label()}, {dict(PLATE.params)}")


if __name__ == "__main__":
    main()

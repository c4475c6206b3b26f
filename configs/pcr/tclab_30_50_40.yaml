# A TCLab program: heater 1 holds T1 at 30, then 50, then 40 C (the TCLab's time constants are minutes).
# Set points and holds as a PCR program's; the limits are the TCLab's (host trip 70 C, docs/tclab.md).
name: TCLab 30-50-40
description: T1 held at 30 C, 50 C and 40 C, 10 min each inside +-0.5 C
hold_band_c: 0.5
limits: {min_c: 20, max_c: 65, max_temperature_c: 70, max_rate_c_per_s: 5, runaway_window_s: 120, min_rise_c: 1}
spec: {max_overshoot_c: 1.0, max_hold_error_c: 0.5, hold_after_s: 120}   # on a TCLab: from 2 min into each hold
stages:
  - name: holds
    steps:
      - {name: low, temperature_c: 30, hold_s: 600}
      - {name: high, temperature_c: 50, hold_s: 600}
      - {name: middle, temperature_c: 40, hold_s: 600}

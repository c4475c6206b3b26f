# Multi-level open-loop test including 0 V, with the fan on only while cooling (heater at 0 V).
name: multilevel_fan_while_cooling
description: random levels 0 / 1.5 / 2.5 / 3.2 V held 6 s; fan on while the heater is off
duration_s: 90
dt_s: 0.055
fan: cooling
input:
  kind: multilevel
  levels_v: [0.0, 1.5, 2.5, 3.2]
  hold_s: 6
  seed: 2

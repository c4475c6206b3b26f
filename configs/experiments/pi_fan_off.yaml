# The estimation record's PI and set points with the fan OFF (60 s). The demo fits the gray-box
# thermal network on this record together with pi_identification.yaml: with the fan in one state
# only, the film temperature T1 cannot separate C1, C2, G12, G1a, G2a (a two-node network has
# four transfer-function coefficients for five unknowns); fan on + fan off determine all of them
# and the fan factor (docs/identification.md).
name: pi_fan_off
description: PI on v^2 with set-point steps 55 -> 95 -> 72 C and a PRBS dither, fan off
duration_s: 60
dt_s: 0.055
fan: "off"
max_temperature_c: 110
pi:
  kc_v2_per_c: 0.2
  ti_s: 0.4
  setpoints: [[0, 55], [20, 95], [40, 72], [60, 55], [80, 85], [100, 60]]
  dither: {amplitude_v2: 0.4, bit_s: 0.22, seed: 3}

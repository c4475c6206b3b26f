# Closed loop under a roughly tuned PI on u = v^2, with set-point steps between the PCR
# temperatures (55 / 72 / 95 C) like the paper's identification data, plus a small PRBS
# dither on u so that the record excites the plant between the steps as well.
name: pi_identification
description: PI on v^2 with set-point steps 55 -> 95 -> 72 -> 55 -> 85 -> 60 C and a PRBS dither
duration_s: 120
dt_s: 0.055
fan: always_on
max_temperature_c: 110
pi:
  kc_v2_per_c: 0.2
  ti_s: 0.4
  setpoints: [[0, 55], [20, 95], [40, 72], [60, 55], [80, 85], [100, 60]]
  dither: {amplitude_v2: 0.4, bit_s: 0.22, seed: 3}

# The demo's validation record: the same rough PI on u = v^2 as pi_identification.yaml,
# other set points and another PRBS dither sequence, so the fit is judged on data it
# has not seen.
name: pi_validation
description: PI on v^2 with set-point steps 60 -> 90 -> 50 -> 75 C and another PRBS dither
duration_s: 80
dt_s: 0.055
fan: always_on
max_temperature_c: 110
pi:
  kc_v2_per_c: 0.2
  ti_s: 0.4
  setpoints: [[0, 60], [20, 90], [40, 50], [60, 75]]
  dither: {amplitude_v2: 0.4, bit_s: 0.22, seed: 11}

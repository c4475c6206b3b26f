# Table 1 validation record: the same rough PI, a different set-point sequence, 300 s.
name: table1_validation
description: rough PI, 18 set-point steps between 45 and 91 C, 300 s
duration_s: 300
dt_s: 0.055
fan: always_on
max_temperature_c: 110
pi:
  kc_v2_per_c: 0.2
  ti_s: 0.4
  setpoints: [[0, 57], [12, 45], [30, 80], [44, 76], [60, 48], [75, 77], [92, 68], [108, 91],
              [125, 50], [140, 83], [158, 78], [172, 62], [190, 89], [206, 72], [222, 60],
              [240, 74], [262, 85], [282, 67]]

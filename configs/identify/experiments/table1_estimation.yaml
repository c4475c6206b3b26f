# Table 1 estimation record, made as the paper made its own: the chip under a roughly
# tuned PI (here on u = v^2, the board's experiment PI) following set-point steps of
# irregular level and length across the PCR range, 300 s. No dither: the paper had none.
name: table1_estimation
description: rough PI, 19 set-point steps between 42 and 94 C, 300 s
duration_s: 300
dt_s: 0.055
fan: always_on
max_temperature_c: 110
pi:
  kc_v2_per_c: 0.2
  ti_s: 0.4
  setpoints: [[0, 55], [20, 92], [38, 63], [52, 42], [68, 70], [84, 84], [98, 65], [112, 55],
              [132, 94], [148, 80], [168, 55], [182, 93], [198, 46], [214, 83], [230, 90],
              [244, 69], [258, 43], [274, 87], [288, 54]]

# Open-loop voltage step like the paper's Fig. 4: settle at 2.25 V (67.9 C on model 4),
# then step to 3.0 V and watch the jump and the slow creep.
name: step_2v25_to_3v
description: heater voltage step 2.25 V -> 3.0 V after 40 s of settling (paper Fig. 4)
duration_s: 70
dt_s: 0.055
fan: always_on
input:
  kind: step
  v0_v: 2.25
  v1_v: 3.0
  at_s: 40

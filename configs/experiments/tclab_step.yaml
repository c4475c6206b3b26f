# A TCLab's heater 1 stepped 0 -> 60 % after 10 s, held for 15 minutes (T1's time constant is minutes).
name: tclab_step
description: TCLab heater 1 step 0 -> 60 % at 10 s, 15 min (run with --device tclab:// or tclabsim://)
duration_s: 900
input:
  kind: step
  v0_pct: 0
  v1_pct: 60
  at_s: 10

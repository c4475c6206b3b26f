# A TCLab's heater 1 as a PRBS between 20 and 70 %: 60 s bits excite the minutes-long mode of T1.
name: tclab_prbs
description: TCLab heater 1 PRBS 20 / 70 %, bit 60 s, order 7, 20 min (--device tclab:// or tclabsim://)
duration_s: 1200
input:
  kind: prbs
  low_pct: 20
  high_pct: 70
  bit_s: 60
  order: 7
  seed: 1

# A standard three-step PCR: initial denaturation, 30 cycles of
# denature / anneal / extend, final extension, then hold until stopped.
name: standard 3-step PCR
description: 2 min at 95 C, 30 x (95 C 10 s, 55 C 15 s, 72 C 20 s), 72 C 60 s, hold at 50 C
hold_band_c: 0.5
stages:
  - name: initial denaturation
    steps:
      - {name: denature, temperature_c: 95, hold_s: 120}
  - name: cycling
    cycles: 30
    steps:
      - {name: denature, temperature_c: 95, hold_s: 10}
      - {name: anneal, temperature_c: 55, hold_s: 15}
      - {name: extend, temperature_c: 72, hold_s: 20}
  - name: final
    steps:
      - {name: final extension, temperature_c: 72, hold_s: 60}
      # hold_s 0 on the last step: hold until stopped. The chip cools passively,
      # so the hold is above room temperature (no 4 C hold without a lid or Peltier).
      - {name: final hold, temperature_c: 50, hold_s: 0}

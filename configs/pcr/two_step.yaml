# Two-step PCR: combined anneal/extend at 60 C.
name: two-step PCR
description: 95 C 60 s, 35 x (95 C 5 s, 60 C 20 s), 60 C 30 s
stages:
  - name: initial denaturation
    steps:
      - {name: denature, temperature_c: 95, hold_s: 60}
  - name: cycling
    cycles: 35
    steps:
      - {name: denature, temperature_c: 95, hold_s: 5}
      - {name: anneal/extend, temperature_c: 60, hold_s: 20}
  - name: final
    steps:
      - {name: final extension, temperature_c: 60, hold_s: 30}

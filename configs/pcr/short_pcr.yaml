# A short PCR for the demo: the three PCR temperatures with short holds, 10 cycles.
name: short PCR (10 cycles)
description: 95 C 30 s; 10 x (95 C 5 s, 55 C 10 s, 72 C 10 s); 72 C 30 s
stages:
  - name: initial denaturation
    steps:
      - {name: denature, temperature_c: 95, hold_s: 30}
  - name: cycling
    cycles: 10
    steps:
      - {name: denature, temperature_c: 95, hold_s: 5}
      - {name: anneal, temperature_c: 55, hold_s: 10}
      - {name: extend, temperature_c: 72, hold_s: 10}
  - name: final
    steps:
      - {name: final extension, temperature_c: 72, hold_s: 30}

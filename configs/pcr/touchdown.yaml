# Touchdown PCR: the annealing temperature starts high and drops 0.5 C per
# cycle for 10 cycles (65 -> 60 C), then 20 cycles at 60 C.
name: touchdown PCR
description: 95 C 60 s; 30 x (95 C 10 s, anneal 65 C -0.5 C/cycle for 10 cycles, 72 C 20 s); 72 C 60 s
stages:
  - name: initial denaturation
    steps:
      - {name: denature, temperature_c: 95, hold_s: 60}
  - name: touchdown cycling
    cycles: 30
    steps:
      - {name: denature, temperature_c: 95, hold_s: 10}
      - name: anneal
        temperature_c: 65
        hold_s: 15
        touchdown: {delta_c: -0.5, start_cycle: 2, cycles: 10}
      - {name: extend, temperature_c: 72, hold_s: 20}
  - name: final
    steps:
      - {name: final extension, temperature_c: 72, hold_s: 60}

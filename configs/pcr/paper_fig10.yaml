# The set-point sequence of the paper's Figs. 10-12: steps between the three
# PCR temperatures 95 / 55 / 72 C, covering all six transitions
# (55->95, 95->55, 55->72, 72->95, 95->72, 72->55), each held 10 s.
name: paper Fig. 10 set points
description: from room temperature to 55 C, then 95, 55, 72, 95, 72, 55 C, 10 s each
stages:
  - name: start
    steps:
      - {name: preheat, temperature_c: 55, hold_s: 10}
  - name: steps
    steps:
      - {name: denature, temperature_c: 95, hold_s: 10}
      - {name: anneal, temperature_c: 55, hold_s: 10}
      - {name: extend, temperature_c: 72, hold_s: 10}
      - {name: denature, temperature_c: 95, hold_s: 10}
      - {name: extend, temperature_c: 72, hold_s: 10}
      - {name: anneal, temperature_c: 55, hold_s: 10}

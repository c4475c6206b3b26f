# Open-loop PRBS between 1.5 V and 3.0 V: a 9-bit maximal-length sequence (period 511 bits)
# with bits of 0.55 s, so both the fast (0.4 s) and the slow (9 s) mode of the chip are excited.
name: prbs_1v5_3v
description: PRBS 1.5 / 3.0 V, bit 0.55 s, order 9
duration_s: 90
dt_s: 0.055
fan: always_on
input:
  kind: prbs
  low_v: 1.5
  high_v: 3.0
  bit_s: 0.55
  order: 9
  seed: 1

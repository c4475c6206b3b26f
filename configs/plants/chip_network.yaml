# A two-node lumped thermal model of the chip whose linearisation at ambient, with the
# fan on, equals paper model 4: poles -0.110 and -2.547 1/s, zero -0.229 1/s, DC gain
# 7.96 C/V^2. How the numbers were chosen: docs/board.md, "The thermal-network plant".
kind: thermal_network
name: chip_network
description: membrane with the Pt film (node 1) and chamber/frame (node 2); P = v^2 / R(T1)
C1_j_per_k: 0.0009317   # membrane + film: 1 / (R(25 C) b1)
C2_j_per_k: 0.008       # chamber, liquid and frame (free choice, see docs)
G12_w_per_k: 0.001429
G1a_w_per_k: 0.0005554  # fan off; x fan_factor with the fan on
G2a_w_per_k: 0.0002663  # fan off; x fan_factor with the fan on
fan_factor: 1.5
R0_ohm: 100.0           # Pt film: IEC 60751 coefficients
A: 3.9083e-3
B: -5.775e-7
ambient_c: 25.0
noise_std_c: 0.02
v_max_v: 4.0              # supply limit: with P = v^2/R(T) the film needs ~3.3 V to hold 95 C; 4 V gives
                         # headroom like model 4's at 3.5 V (scripts/board_numbers.py: the steady state at the limit)
seed: 0

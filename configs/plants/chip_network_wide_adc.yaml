# chip_network.yaml (the two-node network chip) behind a front end with more range: amplifier
# gain 32 instead of 35, so the ADC reads 90.0 .. 168.1 ohm instead of 90.0 .. 161.4 ohm. A film
# 5 % above 100 ohm (configs/robustness/network_batch.yaml draws R0 +-5 %) spans up to 164.6 ohm
# at 150 C, which the default front end refuses (docs/board.md, "The front end must be able to
# read the film"). Everything else is chip_network.yaml's.
kind: thermal_network
name: chip_network_wide_adc
description: chip_network behind a front end that reads a film up to 168 ohm (amp_gain 32)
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
                         # the headroom model 4 has at 3.5 V (steady state ~125 C at the limit)
seed: 0
sensor:
  amp_gain: 32.0         # (0.09 V + 2.5 V / 32) / 1 mA = 168.1 ohm at the ADC full scale

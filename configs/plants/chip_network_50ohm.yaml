# A second two-node thermal-network chip, not in the model set and unlike chip_network.yaml:
# a 50-ohm Pt film (so the board's default front end, offset 90 mV at 1 mA, cannot read it:
# this chip has its own front end, 2 mA sense current), a frame three times as heavy
# (C2 x 3: the slow mode is ~3x slower), and a cooler room (20 C). See docs/board.md.
kind: thermal_network
name: chip_network_50ohm
description: 50-ohm film, heavy frame (C2 x3), 20 C ambient; own front end (2 mA sense current)
C1_j_per_k: 0.0009317
C2_j_per_k: 0.024        # 3 x chip_network's 0.008
G12_w_per_k: 0.001429
G1a_w_per_k: 0.0005554   # fan off; x fan_factor with the fan on
G2a_w_per_k: 0.0002663   # fan off; x fan_factor with the fan on
fan_factor: 1.5
R0_ohm: 50.0
A: 3.9083e-3
B: -5.775e-7
ambient_c: 20.0
noise_std_c: 0.02
v_max_v: 3.3             # 3.3^2 / R(95 C) = 160 mW, 2x what 95 C needs: the heavy frame charges slowly, so
                         # the heater needs more headroom than chip_network.yaml (1.46x at 4 V) to heat fast
seed: 0
sensor:
  sense_current_a: 0.002   # 2 mA through 50..79 ohm (0..150 C): 100..157 mV, the default's window

# A spread of TCLab units around the default plant (configs/plants/tclab.yaml), for
#   thermo-casadi robustness --spread configs/robustness/tclab_units.yaml --samples 20
# (controller default: the shipped TCLab gains; program default: tclab_30_50_40). The sizes
# follow the measured records of tests/data/tclab/: heater 1's rise at 50 % spans 32-42 C
# between units (alpha1 and U +-15 %), T2 follows T1 by a third to a half (coupling +-30 %),
# the sensor's contact differs (tau_sensor +-30 %), rooms are 20-26 C. docs/tclab.md.
name: tclab_units
plant: ../plants/tclab.yaml
distribution: uniform
parameters:
  alpha1_w_per_pct: {relative: 0.15}
  u_w_per_m2k: {relative: 0.15}
  coupling_area_m2: {relative: 0.3}
  tau_sensor_s: {relative: 0.3}
  ambient_c: {absolute: 3.0}

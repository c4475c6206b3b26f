# A batch of two-node thermal-network chips (configs/plants/chip_network.yaml behind a front end
# with more range, chip_network_wide_adc.yaml: a film 5 % above 100 ohm leaves the default's
# window at 150 C and is refused before anything runs): the membrane's
# and the chamber's heat capacities (the thermal mass) +-10 %, the Pt film's R0 +-5 % (the
# heater power v^2/R and the sensor's calibration move with it), uniform. The worked example
# of docs/robustness.md:
#   thermo-casadi robustness --spread configs/robustness/network_batch.yaml --controller default
#   thermo-casadi robustness --spread configs/robustness/network_batch.yaml --controller paper
name: network_batch
plant: ../plants/chip_network_wide_adc.yaml
distribution: uniform
parameters:
  C1_j_per_k: {relative: 0.10}
  C2_j_per_k: {relative: 0.10}
  R0_ohm: {relative: 0.05}

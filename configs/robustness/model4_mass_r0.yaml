# Paper-model-4 chips whose thermal mass varies +-10 % (every time constant with it: time_scale)
# and whose Pt film's R0 varies +-5 % (the heater power v^2/R0, so the gain per V^2, moves by
# about -+5 %: gain), uniform. The worked example of docs/robustness.md compares the default
# controller and the paper's PI on it:
#   thermo-casadi robustness --spread configs/robustness/model4_mass_r0.yaml --controller default
#   thermo-casadi robustness --spread configs/robustness/model4_mass_r0.yaml --controller paper
name: model4_mass_r0
plant: ../plants/paper_model4.yaml
distribution: uniform
parameters:
  time_scale: {relative: 0.10}
  gain: {relative: 0.05}

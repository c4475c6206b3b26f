# Table 1 without the board stack: the same five structures on closed-loop data from the
# small generator in thermo_casadi/identify/synthetic.py (paper model 4 under a rough PI on
# the voltage, 12-bit DAC, 16-bit ADC, 0.05 C noise). The main job is paper_table1.yaml.
# Reproduce Table 1 of "Modeling and control of thermal microsystems":
# fit the paper's five structures (and its third-order check) to closed-loop data made as the paper made
# its own (paper model 4 as the plant under a roughly tuned PI on the voltage,
# 12-bit DAC, 16-bit ADC, 0.05 C sensor noise), and choose the simplest model
# within 5 % of the best validation ISE -- the paper's reasoning for model 4.
#   thermo-casadi identify configs/identify/paper_table1_synthetic.yaml --out out/paper_table1_synthetic
name: paper_table1_synthetic
datasets:
  # generated from a seed (thermo_casadi.identify.synthetic); the CSVs are
  # written to <out>/data/ so they can be inspected or re-used
  estimation:
    - synthetic: {seed: 1, duration_s: 300, noise_std_c: 0.05, write: estimation.csv}
  validation:
    - synthetic: {seed: 2, duration_s: 300, noise_std_c: 0.05, write: validation.csv}
structures:
  - {name: m1, n: 2, m: 1, input: v2, zero: false}
  - {name: m2, n: 2, m: 1, input: v, zero: true}
  - {name: m3, n: 2, m: 1, input: v2, zero: true}
  - {name: m4, n: 2, m: 2, input: v2, zero: true}
  - {name: m5, n: 2, m: 3, input: v2, zero: true}
  # the paper: "We identified the third order dynamic model also. Its performance is almost the same."
  - {name: n3, n: 3, m: 2, input: v2, zero: true}
solver: lm
initial_state: steady
ambient_c: estimate
solver_options: {max_iterations: 300}
selection: {rule: simplest, within_percent: 5, metric: auto}

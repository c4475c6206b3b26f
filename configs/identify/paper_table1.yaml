# Reproduce Table 1 of "Modeling and control of thermal microsystems": data made as the
# paper made its own -- the (simulated) board with paper model 4 as the plant, the chip
# under a roughly tuned PI following set-point steps -- then fit the paper's five
# structures (and its third-order check) and choose the simplest model within 5 % of the
# best validation ISE, the paper's reasoning for model 4.
#   thermo-casadi identify configs/identify/paper_table1.yaml --out out/paper_table1
# Each record is the `thermo-casadi experiment` command run in-process on the simulated
# board; the CSVs are written to <out>/data/.
name: paper_table1
datasets:
  estimation:
    - experiment: {config: experiments/table1_estimation.yaml, plant: ../plants/paper_model4.yaml,
                   noise_std_c: 0.05, seed: 1, write: estimation.csv}
  validation:
    - experiment: {config: experiments/table1_validation.yaml, plant: ../plants/paper_model4.yaml,
                   noise_std_c: 0.05, seed: 2, write: validation.csv}
structures:
  - {name: m1, n: 2, m: 1, input: v2, zero: false}
  - {name: m2, n: 2, m: 1, input: v, zero: true}
  - {name: m3, n: 2, m: 1, input: v2, zero: true}
  - {name: m4, n: 2, m: 2, input: v2, zero: true}
  - {name: m5, n: 2, m: 3, input: v2, zero: true}
  # the paper: "We identified the third order dynamic model also. Its performance is almost the same."
  - {name: n3, n: 3, m: 2, input: v2, zero: true}
solver: lm
# the board applies v_0 at t_0 to a chip at ambient: the records start at rest, not in
# the steady state of v_0
initial_state: zero
ambient_c: estimate
solver_options: {max_iterations: 300}
selection: {rule: simplest, within_percent: 5, metric: auto}

# Table 1 again, on the board's thermal_network plant: a two-node physical model of the
# chip (P = v^2 / R(T) with a platinum film, fan cooling) whose linearisation is paper
# model 4 -- a plant that is NOT in the model set, like the paper's chip.
#   thermo-casadi identify configs/identify/chip_network_table1.yaml --out out/chip_network_table1
# Each record is the `thermo-casadi experiment` command run in-process on the simulated board.
name: chip_network_table1
datasets:
  estimation:   # PI on v^2 with set-point steps 55 -> 95 -> 72 -> 55 -> 85 -> 60 C and a PRBS dither, 120 s
    - experiment: {config: ../experiments/pi_identification.yaml, plant: ../plants/chip_network.yaml}
  validation:   # open-loop PRBS between 1.5 and 3.0 V, 90 s
    - experiment: {config: ../experiments/prbs_model4.yaml, plant: ../plants/chip_network.yaml, seed: 1}
structures:
  - {name: m1, n: 2, m: 1, input: v2, zero: false}
  - {name: m2, n: 2, m: 1, input: v, zero: true}
  - {name: m3, n: 2, m: 1, input: v2, zero: true}
  - {name: m4, n: 2, m: 2, input: v2, zero: true}
  - {name: m5, n: 2, m: 3, input: v2, zero: true}
  - {name: n3, n: 3, m: 2, input: v2, zero: true}
solver: lm
# both records start at ambient with the heater off before t_0 (the board applies v_0 at t_0)
initial_state: zero
ambient_c: estimate
solver_options: {max_iterations: 300}
selection: {rule: simplest, within_percent: 5, metric: auto}

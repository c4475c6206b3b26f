# ITSE tuning that reproduces the paper (kc 0.2107, ti 0.2242 s) within 3 %:
#   thermo-casadi tune configs/tune/paper_model4.yaml --out out/tune
model: ../models/paper_table1_model4.yaml
tau_s: 0.2            # desired response 1/(tau^2 s^2 + 1.414 tau s + 1)
dt_s: 0.055           # sample time of the loop
horizon_s: 1.25       # samples t_k = k dt <= 1.25 s, i.e. k = 0..22 (1.21 <= horizon < 1.265 gives the same)
discretisation: before  # integral updated before the output: z_k = z_{k-1} + kc/ti dt e_k, q_k = kc e_k + z_k
solver: lm            # or ipopt
start: [0.1, 0.5]     # initial kc, ti_s
sweep_tau_s: [0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5]   # trade-off plot (horizon scaled with tau)

# ITSE tuning of the TCLab's default controller (heater 1 %, T1 C, 1 s samples):
#   thermo-casadi tune configs/tune/tclab.yaml --out out/tune_tclab
# configs/tune/tclab_gains.json is that gains.json, shipped: the TCLab default controller
# (run it as default:configs/tune/tclab_gains.json; docs/tclab.md). The heater's 0..100 % limit is
# not part of the ITSE problem (a unit step on the linear model); the closed-loop test on the emulator
# runs configs/pcr/tclab_30_50_40.yaml with the limit (tests/test_tclab_control.py).
model: ../models/tclab_heater1.yaml
tau_s: 60.0            # desired response 1/(tau^2 s^2 + 1.414 tau s + 1): the plant's slow pole is ~170 s
dt_s: 1.0
horizon_s: 360.0       # six tau
discretisation: before
solver: lm
start: [5.0, 100.0]    # kc in % per C, ti in s (the paper's start is for a chip's q per C)
reference_tau_s: 30.0  # the default preset's reference filter for these gains (the chip's 0.1 s overshoots 3 C)

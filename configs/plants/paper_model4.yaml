# The default simulated chip (what `--device sim` uses without --plant): paper model 4 as a
# Hammerstein plant. thermo_casadi/board/simconfig.py builds the same thing in code
# (default_sim_config), so the default works from an installed package;
# tests/test_plant.py checks that the two agree.
kind: hammerstein
name: paper_model4
description: Table 1 of the paper, model 4 (n=2, m=2, u=v^2), ambient 25 C.
structure: {n: 2, m: 2, input: v2, zero: true}
params: {a1: 2.657, a2: 0.281, b1: 9.781, b2: 2.236, p1: 0.0129}
ambient_c: 25.0
noise_std_c: 0.02     # sensor noise before the ADC, C (1 sigma)
v_max_v: 3.5          # heater supply limit, V
seed: 0

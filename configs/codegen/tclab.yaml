# The TCLab default controller as C code (heater 1 % out, T1 C in, 1 s samples):
#   thermo-casadi codegen configs/codegen/tclab.yaml --out out/codegen_tclab
gains: ../tune/tclab_gains.json   # relative to this file; the model (tclab_heater1) and reference_tau_s come with it
v_max_v: 100.0                    # the law's input limit in the model's input unit: heater 1 at 100 %
kind: model_following             # the default preset (loop delay compensated)
anti_windup: conditional
parameters: passed
name: thermo_tclab                # C symbol prefix

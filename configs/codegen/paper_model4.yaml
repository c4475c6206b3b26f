# The paper's controller as C code:
#   thermo-casadi tune configs/tune/paper_model4.yaml --out out/tune
#   thermo-casadi codegen configs/codegen/paper_model4.yaml --out out/codegen
gains: ../../out/tune/gains.json   # relative to this file; the model is taken from gains.json
v_max_v: 3.5                        # heater limit (V)
kind: linearizing                   # the paper's; or model_following (our default), linear_v (Fig. 12)
anti_windup: conditional            # or back_calculation, none
parameters: passed                  # or baked (constants in the C code, params input empty)
name: thermo_pi                     # C symbol prefix

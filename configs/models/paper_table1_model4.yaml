# Table 1 of the paper, model 4. Generated from thermo_casadi/model/paper.py;
# tests/test_paper_models.py checks that the two agree.
name: paper_table1_model4
source: Table 1 of 'Modeling and control of thermal microsystems', model 4 (paper
  ISE 18.43).
structure:
  n: 2
  m: 2
  input: v2
  zero: true
params:
  a1: 2.657
  a2: 0.281
  b1: 9.781
  b2: 2.236
  p1: 0.0129
ambient_c: 25.0
dt_s: 0.055

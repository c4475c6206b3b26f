# Table 1 of the paper, model 5. Generated from thermo_casadi/model/paper.py;
# tests/test_paper_models.py checks that the two agree.
name: paper_table1_model5
source: Table 1 of 'Modeling and control of thermal microsystems', model 5 (paper
  ISE 17.84).
structure:
  n: 2
  m: 3
  input: v2
  zero: true
params:
  a1: 2.604
  a2: 0.272
  b1: 9.79
  b2: 2.194
  p1: 0.0142
  p2: 0.001
ambient_c: 25.0
dt_s: 0.055

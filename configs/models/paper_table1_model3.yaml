# Table 1 of the paper, model 3. Generated from thermo_casadi/model/paper.py;
# tests/test_paper_models.py checks that the two agree.
name: paper_table1_model3
source: Table 1 of 'Modeling and control of thermal microsystems', model 3 (paper
  ISE 122.7).
structure:
  n: 2
  m: 1
  input: v2
  zero: true
params:
  a1: 2.246
  a2: 0.195
  b1: 9.09
  b2: 1.666
ambient_c: 25.0
dt_s: 0.055

# Table 1 of the paper, model 2. Generated from thermo_casadi/model/paper.py;
# tests/test_paper_models.py checks that the two agree.
name: paper_table1_model2
source: Table 1 of 'Modeling and control of thermal microsystems', model 2 (paper
  ISE 1464.5).
structure:
  n: 2
  m: 1
  input: v
  zero: true
params:
  a1: 5.974
  a2: 1.028
  b1: 56.7
  b2: 27.92
ambient_c: 25.0
dt_s: 0.055

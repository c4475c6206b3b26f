# Table 1 of the paper, model 1. Generated from thermo_casadi/model/paper.py;
# tests/test_paper_models.py checks that the two agree.
# The paper's row for model 1 is garbled: a2 is not printed. a2 = b2 / 7.957
# gives model 4's DC gain; treat these numbers as indicative only.
name: paper_table1_model1
source: 'Table 1 of ''Modeling and control of thermal microsystems'', model 1 (paper
  ISE 1232.4). Row garbled in the source: a2 is not printed; a2 = b2 / 7.957 gives
  model 4''s DC gain (indicative only).'
structure:
  n: 2
  m: 1
  input: v2
  zero: false
params:
  a1: 177.4
  a2: 10.68
  b2: 84.98
ambient_c: 25.0
dt_s: 0.055

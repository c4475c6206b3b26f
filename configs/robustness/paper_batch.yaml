# A batch of paper-model-4 chips as the issue describes it: thermal time scale +-10 %,
# gain +-8 %, ambient +-2 C (uniform). The measured spread behind "will one tuning hold
# for every chip?"; see docs/robustness.md.
#   thermo-casadi robustness --spread configs/robustness/paper_batch.yaml --samples 1000
name: paper_batch
plant: ../plants/paper_model4.yaml
distribution: uniform
parameters:
  time_scale: {relative: 0.10}
  gain: {relative: 0.08}
  ambient_c: {absolute: 2.0}

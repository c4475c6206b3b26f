# Paper model 4 (from its model file) behind a bad cable and a sensor that breaks at 30 s:
# a demo for the driver's retries and the control loop's sensor-fault handling.
kind: hammerstein
model: ../models/paper_table1_model4.yaml
noise_std_c: 0.02
v_max_v: 3.5
seed: 1
faults:
  drop_prob: 0.02
  corrupt_prob: 0.02
  garbage_prob: 0.02
  sensor_open_at_s: 30.0

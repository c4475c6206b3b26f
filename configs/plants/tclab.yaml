# The Temperature Control Lab (an Arduino shield with two TIP31C heaters and two TMP36
# sensors), emulated by tclabsim:// and board-sim --board tclab. The energy balance and
# where each number comes from: docs/tclab.md.
kind: tclab
name: tclab
description: TCLab two-heater energy balance (the course's model; alpha, coupling, mass, sensor lag fitted to measured records), TMP36 + 10-bit ADC, sketch 2.0.1
ambient_c: 23.0
u_w_per_m2k: 10.0          # natural convection
area_m2: 1.2e-3            # each heater's surface to the room (12 cm^2; the two-heater course scripts use 10)
coupling_area_m2: 1.08e-3  # heater-to-heater exchange, an effective area (air gap and the board); fitted, scripts/tclab_fit.py
mass_kg: 0.0078            # each heater with its share of the board; fitted
cp_j_per_kgk: 500.0
emissivity: 0.9
alpha1_w_per_pct: 0.0193   # heater 1: W per % at the default P1 = 200; fitted
alpha2_w_per_pct: 0.0145   # heater 2: W per % at the default P2 = 100 (the course's ratio to alpha1 kept)
pwm_ref1: 200.0
pwm_ref2: 100.0
tau_sensor_s: 30.0         # heater-to-sensor lag; fitted
noise_std_c: 0.04
seed: 0
dt_s: 1.0                  # lock-step: plant time per Q1 command
firmware: "2.0.1"
boot_s: 1.0                # the Uno ignores the line this long after the port opens (DTR reset)

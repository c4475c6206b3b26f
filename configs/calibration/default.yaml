# The default calibration (Calibration() in thermo_casadi/board/calibration.py): a Pt100-like
# film read with 1 mA, amplified 35x after subtracting 0.09 V, on a 16-bit ADC with a 2.5 V
# reference (~350 codes per C over -25..+162 C); 12-bit DAC into a supply with 5 V full scale.
# `thermo-casadi calibrate` fits r0_ohm and a_per_c of a real chip (docs/board.md).
name: default
r0_ohm: 100.0
a_per_c: 0.0039083
b_per_c2: -5.775e-07
sense_current_a: 0.001
amp_gain: 35.0
amp_offset_v: 0.09
adc_vref_v: 2.5
adc_bits: 16
dac_bits: 12
dac_full_scale_v: 5.0
v_max_v: 3.5

# The geared DC motor of plant=dc_motor as an FMU (the project's own, built from plants/fmus/dc_motor.c
# into the user's cache on first use), with the same PWM, ADC, noise and one-sample delay:
#   python -m pipeline experiment=vtiger_dc_motor plant=fmu_dc_motor
defaults:
  - fmu
  - override /controller@_global_.controller: pid_dc_motor
  - _self_

path: example:dc_motor
input: u
output: speed
sample_time: 0.01
input_unit: V
output_unit: rpm
input_limits: [0.0, 5.0]   # power supply range, V
input_bits: 8              # PWM resolution
input_delay: 1             # the PWM duty computed from y(k) is written at the next tick
noise_std: 0.3             # rpm after the F/V converter
output_range: [0.0, 100.0] # ADC full scale, rpm
output_bits: 12
name: fmu_dc_motor
reference_model: {num: [1.0], den: [0.0021706, 0.09318, 1.0]}   # 1/(0.04659 s + 1)^2: auto's M for plant=dc_motor

# The DC motor FMU of plant=fmu_dc_motor as a position servo: its output-shaft angle, driven
# both ways (+-5 V) through the same 0.4 V friction dead band: a servo with an input dead zone, as
# the ultrasonic motor of the M-VRFT-D paper is.
#   python -m pipeline plant=fmu_servo method=mvrft_d
defaults:
  - fmu
  - override /controller@_global_.controller: pid_servo
  - _self_

path: example:dc_motor
input: u
output: angle
sample_time: 0.005
input_unit: V
output_unit: deg
input_limits: [-5.0, 5.0]  # bipolar driver, V
input_bits: 10             # PWM resolution over the +-5 V
noise_std: 0.02            # encoder noise, deg
name: fmu_servo
reference_model: {num: [1.0], den: [0.01, 0.2, 1.0]}   # 1/(0.1 s + 1)^2

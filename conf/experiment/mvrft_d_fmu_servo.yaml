# @package _global_
# M-VRFT-D on an FMU: the DC-motor position servo of plant=fmu_servo (a 0.4 V friction dead band),
# stepped 15 deg from rest for 2 s as Case 1 of the M-VRFT-D paper steps the ultrasonic motor;
# the dead-zone estimate a is in volts here.
#   python -m pipeline experiment=mvrft_d_fmu_servo
defaults:
  - override /plant: fmu_servo
  - override /method: mvrft_d

data:
  amplitude: 15.0           # deg
  duration: 2.0             # s

method:
  a0: 0.2                   # V
  a_bounds: [0.0, 2.0]      # V

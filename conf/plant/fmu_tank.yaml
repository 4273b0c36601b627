# A pump-filled, gravity-drained tank with a 15 % pump dead band, as an FMU (the project's own,
# plants/fmus/tank.c): a nonlinear plant (square-root outflow, spill at 40 cm) for M-VRFT-D.
#   python -m pipeline plant=fmu_tank method=mvrft_d method.a0=5 'method.a_bounds=[0,40]'
defaults:
  - fmu
  - _self_

path: example:tank
input: u
output: level
sample_time: 0.2
input_unit: "%"
output_unit: cm
input_limits: [0.0, 100.0] # pump command, %
noise_std: 0.02            # level sensor, cm
name: fmu_tank
reference_model: {num: [1.0], den: [64.0, 16.0, 1.0]}   # 1/(8 s + 1)^2, for the fill from empty to 10 cm

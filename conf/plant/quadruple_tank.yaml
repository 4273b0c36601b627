# The quadruple tank (Johansson 2000) linearised at its minimum-phase (P-) or non-minimum-phase (P+)
# operating point: the lower tanks' levels (sensor volts) against the two pump voltages, time in
# seconds (plants/mimo.py). Multivariable: method=vrft with controller=pi_diagonal | pi_full.
defaults:
  - override /controller@_global_.controller: pi_diagonal
  - override /data@_global_.data: prbs_quadruple_tank
  - _self_

_target_: plants.mimo.quadruple_tank
phase: minimum            # minimum (P-, gamma1 + gamma2 = 1.3) | nonminimum (P+, 0.77)
sample_time: 1.0          # seconds
noise_std: 0.01           # level sensor noise, V, on each output (or a list, one per output)
seed: ${seed}

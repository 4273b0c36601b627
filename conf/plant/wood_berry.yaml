# The Wood-Berry distillation column (Wood & Berry 1973): top and bottom methanol compositions
# (mol %) against reflux and steam flows (lb/min), 2 x 2 first order plus dead time, time in
# minutes (plants/mimo.py). Multivariable: method=vrft with controller=pi_diagonal | pi_full.
defaults:
  - override /controller@_global_.controller: pi_diagonal
  - override /data@_global_.data: prbs_wood_berry
  - _self_

_target_: plants.mimo.wood_berry
sample_time: 1.0          # minutes (every dead time is a whole number of samples)
noise_std: 0.02           # composition measurement noise, mol %, on each output (or a list, one per output)
seed: ${seed}

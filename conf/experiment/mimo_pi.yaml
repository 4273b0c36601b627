# @package _global_
# Decentralised against full PI by multivariable VRFT, on the Wood-Berry column and the quadruple
# tank (minimum phase): four jobs, each from its plant's own open-loop PRBS experiment.
#   python -m pipeline -m experiment=mimo_pi
# The full controller's off-diagonal elements act on the other loop's error: compare the jobs'
# coupling (peak off-diagonal step response), J per output and min sv(I + L) in the sweep's table.
defaults:
  - override /plant: wood_berry
  - override /method: vrft

hydra:
  sweeper:
    params:
      plant: wood_berry,quadruple_tank
      controller: pi_diagonal,pi_full

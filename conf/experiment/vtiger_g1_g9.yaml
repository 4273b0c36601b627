# @package _global_
# Section 3 of the V-Tiger paper: G1-G9, ts = 0.01 s, a 100 s step experiment with
# the Ziegler-Nichols PID of eq (22), V-Tiger by PSO (40 particles x 60 iterations) within 0 .. 2x ZN.
#   python -m pipeline -m experiment=vtiger_g1_g9
#   ddtune-report vtiger --sweep latest
defaults:
  - override /plant: g1
  - override /method: vtiger

data:
  duration: 100.0
method:
  # Double the period of the periodic extension by continuing the data's settled tail: with the plain
  # extension the good candidates for the integrating G4 have tails that reach the end of the period,
  # and whether the swarm finds one that does not depends on the seed (see the README's seed study).
  hold: 1

hydra:
  sweeper:
    params:
      plant: g1,g2,g3,g4,g5,g6,g7,g8,g9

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
  # Triple the period of the periodic extension by continuing the data's settled tail. With the
  # plain extension (hold 0) the integrating G4's fast candidates creep back to the reference so
  # slowly that their tails reach the end of the period, and the swarm meets the paper's claim on
  # 2 of 8 seeds; hold 1 on 6 of 8, hold 2 on 8 of 8 (see docs/methods/vtiger.md, seed study).
  hold: 2

hydra:
  sweeper:
    params:
      plant: g1,g2,g3,g4,g5,g6,g7,g8,g9

# @package _global_
# Fig. 5 of the V-Tiger paper: for G1, the virtual-response error against the length
# of the step data used (15, 12, 9, 6, 3 s), with the paper's plain periodic extension (hold: 0).
#   python -m pipeline -m experiment=vtiger_fig5
#   ddtune-report --sweep latest --by method.length_s
defaults:
  - override /plant: g1
  - override /method: vtiger

data:
  duration: 100.0
method:
  hold: 0
  rest_tolerance: 1.0      # keep every candidate: the figure is about the error itself

hydra:
  sweeper:
    params:
      method.length_s: 15,12,9,6,3

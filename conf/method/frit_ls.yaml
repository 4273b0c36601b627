# FRIT by least squares, eq (1) of frit-rls-online-tuning.txt: min sum (C(theta)(1-M)y0 - M u0)^2.
defaults:
  - /optimiser@_global_.optimiser: least_squares

_target_: methods.frit.FRITLS
reference_model:          # ZOH at 1 ms of (0.001 s + 1)^2 / (0.005 s + 1)^2 (section 5.1)
  num: [1.0e-6, 2.0e-3, 1.0]
  den: [2.5e-5, 1.0e-2, 1.0]
  ts: null
  discretisation: zoh
  inverse: causal
filter: none              # not used by FRIT
bounds: null              # {lb, ub} on all parameters; null: the controller's gain box (controller.bounds)
a0: 10.0                  # unused without dead zone
a_bounds: [0.0, 90.0]     # unused without dead zone
prefilter: []

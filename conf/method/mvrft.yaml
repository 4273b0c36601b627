# Modified VRFT (section 2 of mvrft-d-deadzone-usm.txt): minimise mean((C^-1 u0 - ebar)^2).
defaults:
  - /optimiser@_global_.optimiser: cmaes

_target_: methods.mvrft.ModifiedVRFT
reference_model:          # ZOH at 1 ms of (0.001 s + 1)^2 / (0.005 s + 1)^2 (section 5.1)
  num: [1.0e-6, 2.0e-3, 1.0]
  den: [2.5e-5, 1.0e-2, 1.0]
  ts: null
  discretisation: zoh
  inverse: causal
filter: none              # data filter F on u0 and y0: none | m (F = M: no M^-1 noise gain) | {num, den}
bounds: null              # {lb, ub} on all parameters; null: the controller's gain box (controller.bounds)
a0: 10.0                  # unused without dead zone
a_bounds: [0.0, 90.0]     # unused without dead zone
prefilter: []

# M-VRFT-D (eq (2) of mvrft-d-deadzone-usm.txt): x = [KP, KI, KD, a], mean((C^-1 D_a(u0) - ebar)^2),
# tuned by CMA-ES; the tuned controller is the PID followed by the compensator D^_a.
defaults:
  - /optimiser@_global_.optimiser: cmaes

_target_: methods.mvrft.ModifiedVRFTD
reference_model:          # ZOH at 1 ms of (0.001 s + 1)^2 / (0.005 s + 1)^2 (section 5.1)
  num: [1.0e-6, 2.0e-3, 1.0]
  den: [2.5e-5, 1.0e-2, 1.0]
  ts: null
  discretisation: zoh
  inverse: causal
filter: none              # data filter F on u0 and y0: none | m (F = M: no M^-1 noise gain) | {num, den}
bounds: null              # {lb, ub} on [KP, KI, KD, a]; null: controller.bounds plus a_bounds
a0: 10.0                  # initial dead-zone estimate, degrees
a_bounds: [0.0, 90.0]     # the dead-zone part of x_lb, x_ub of section 5.1
prefilter: []

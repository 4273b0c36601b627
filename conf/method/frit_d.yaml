# FRIT with dead-zone compensation (ref. [7] of frit-rls, [8] of mvrft-d): x = [KP, KI, KD, a],
# r~ = C^-1 D_a(u0) + y0; the tuned controller is the PID followed by D^_a.
defaults:
  - /optimiser@_global_.optimiser: cmaes

_target_: methods.frit.FRITD
reference_model:          # ZOH at 1 ms of (0.001 s + 1)^2 / (0.005 s + 1)^2 (section 5.1)
  num: [1.0e-6, 2.0e-3, 1.0]
  den: [2.5e-5, 1.0e-2, 1.0]
  ts: null
  discretisation: zoh
  inverse: causal
filter: none              # not used by FRIT
bounds: null              # {lb, ub} on [KP, KI, KD, a]; null: controller.bounds plus a_bounds
a0: 10.0                  # initial dead-zone estimate, degrees
a_bounds: [0.0, 90.0]     # the dead-zone part of x_lb, x_ub of section 5.1
prefilter: []

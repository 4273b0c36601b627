# Online FRIT-RLS for the feedforward of a 2-DOF loop (section IV of frit-rls-online-tuning.txt):
# u = C_ff(theta) r + C_fb (M r - y), C_fb = KP fixed, C_ff = theta^T psi(z), xi = psi(z) y (eq 9).
defaults:
  - /optimiser@_global_.optimiser: least_squares   # unused: RLS is the solver

_target_: methods.frit_rls.FRITRLS
reference_model:
  num: [1.0]
  den: [0.0025, 0.1, 1.0]
  ts: null
  discretisation: zoh
  inverse: causal
gamma: 100.0
lam: 0.9995
alpha: 1.0e-4
nonnegative: false        # not used in 2-DOF
compensator_a: null
regressor_a: null
period_s: 5.0
feedback_gain: 2.0        # C_fb = KP = 2.0
compare_frozen: true      # also report the same loop with C_ff frozen at theta(0)
prefilter: []

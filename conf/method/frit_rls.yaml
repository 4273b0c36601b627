# Online FRIT-RLS, 1-DOF (section III of frit-rls-online-tuning.txt): RLS with forgetting factor on
# xi = phi (1-M) y, d = M u, gains smoothed by eq (8) and kept non-negative. Tunes inside the loop.
defaults:
  - /optimiser@_global_.optimiser: least_squares   # unused: RLS is the solver

_target_: methods.frit_rls.FRITRLS
reference_model:          # section IV: ZOH of 1/(0.05 s + 1)^2 at the plant's sampling time
  num: [1.0]
  den: [0.0025, 0.1, 1.0]
  ts: null
  discretisation: zoh
  inverse: causal
gamma: 100.0              # P(0) = gamma I
lam: 0.9995               # forgetting factor lambda = 1 - 5e-4
alpha: 1.0e-4             # gain smoothing of eq (8)
nonnegative: true
compensator_a: null       # fixed dead-zone compensator after the PID, degrees (e.g. the unloaded 20)
regressor_a: null         # dead-zone-aware regressor d = M D_a(u), degrees
period_s: 5.0             # SSE between M r and y reported per period
prefilter: []

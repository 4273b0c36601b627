# Decentralised controller of a multivariable plant: C_ii = sum theta_l beta_l(z) over any list of
# basis transfer functions (continuous {num, den} or discrete {num, den, ts}), the same basis on each
# loop (parameter names <name>_ii). The default basis is a gain and an integrator (a PI).
_target_: methods.core.mimo.mimo_basis
full: false
basis:
  - {num: [1.0], den: [1.0]}
  - {num: [1.0], den: [1.0, 0.0]}
names: null               # default theta0, theta1, ...
discretisation: zoh
initial_params: null      # gains of a closed-loop experiment {theta0_11: ..., ...}; null: open loop

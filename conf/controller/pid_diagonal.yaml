# Decentralised (diagonal) PID controller of a multivariable plant: C_ii on each loop, no element between loops,
# each in the backward form of the papers' PID (parameter names KP_ij, KI_ij, KD_ij).
defaults:
  - pi_diagonal
  - _self_

terms: PID

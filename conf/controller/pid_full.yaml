# Full PID controller of a multivariable plant: every element C_ij,
# each in the backward form of the papers' PID (parameter names KP_ij, KI_ij, KD_ij).
defaults:
  - pi_diagonal
  - _self_

full: true
terms: PID

# Full controller of a multivariable plant: every element C_ij over the same basis (basis_diagonal).
defaults:
  - basis_diagonal
  - _self_

full: true

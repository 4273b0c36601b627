_target_: methods.optim.least_squares.LeastSquares
rcond: 1.0e-8             # smallest accepted singular-value ratio of the regressor (persistent excitation)
seed: ${seed}

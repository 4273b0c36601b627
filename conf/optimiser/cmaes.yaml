_target_: methods.optim.cmaes.CMAES
sigma0: 0.3               # fraction of the box width
popsize: null             # null: 4 + 3 ln(n)
max_iter: 500
tolfun: 1.0e-11
tolx: 1.0e-11
seed: ${seed}

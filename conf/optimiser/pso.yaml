_target_: methods.optim.pso.PSO
n_particles: 40
iters: 60
c1: 0.5
c2: 0.3
w: 0.9
seed: ${seed}

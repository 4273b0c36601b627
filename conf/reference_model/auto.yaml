# M(s) = 1/(tau s + 1)^order, critically damped, scaled to the experiment's own loop: tau from the
# 63 % time T63 of the step response of the plant's linear model with the initial controller (in
# open loop: of the plant alone), T63 = 2.15 tau for order 2, divided by speed. Needs a linear plant,
# or recorded data: a periodic record's mean response to its reference's largest edge (it must settle
# before the reference moves again), else a step in the record that settles.
auto: true                # (num and den given on the command line replace it)
num: null
den: null
ts: null
order: 2
# 0.5: half as fast as the initial loop (a ZN loop is fast and oscillatory; its speed without its
# overshoot is often more than a PID can give)
speed: 0.5
discretisation: zoh
inverse: causal
# A multivariable plant's full M: rows of {num, den} (or 0), as plant.tf; null: one M per output
# (auto, or num/den for every output)
tf: null

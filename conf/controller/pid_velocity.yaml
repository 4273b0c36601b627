# Velocity-form PID of mvrft-d section 4: [KP(1-z^-1) + KI + KD(1-z^-1)^2] / (1-z^-1).
_target_: methods.controllers.pid
form: velocity
terms: PID
# eq (22)'s ZN gains in discrete units at ts = 0.01 s: KI*ts, KD/ts
initial_params: {KP: 0.6, KI: 0.00381971, KD: 23.562}

# Velocity-form PID of mvrft-d section 4: [KP(1-z^-1) + KI + KD(1-z^-1)^2] / (1-z^-1).
_target_: methods.controllers.pid
form: velocity
terms: PID

# A cautious PID of the DC-motor position servo (plant=fmu_servo picks it): K(s) = KP + KI/s + KD s
# with s = (1 - z^-1)/ts, slow enough that a 15 deg step neither saturates the +-5 V driver nor
# overshoots; the gain box is what the methods search.
_target_: methods.core.controllers.pid
form: backward
terms: PID
initial_params: {KP: 0.05, KI: 0.01, KD: 0.001}
bounds: {lb: [0.0, 0.0, 0.0], ub: [1.0, 1.0, 0.1]}

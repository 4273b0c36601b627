# Decentralised (diagonal) PI controller of a multivariable plant: C_ii on each loop, no element between loops,
# each in the backward form of the papers' PID (parameter names KP_ij, KI_ij).
_target_: methods.core.mimo.mimo_pid
full: false
form: backward            # backward | velocity | filtered
terms: PI
tau: 0.1                  # the derivative filter's time constant (form: filtered)
discretisation: zoh
initial_params: null      # gains of a closed-loop experiment {KP_11: ..., KI_11: ..., ...}; null: open loop

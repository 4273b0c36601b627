# PID of frit-rls section II: theta^T phi(z), phi = discretised [1, 1/s, s/(tau s + 1)].
_target_: methods.controllers.pid
form: filtered
terms: PID
tau: 0.1
discretisation: zoh

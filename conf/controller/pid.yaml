# PID of v-tiger eq (23): K(s) = KP + KI/s + KD s with s = (1 - z^-1)/ts.
_target_: methods.controllers.pid
form: backward
terms: PID

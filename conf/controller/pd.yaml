_target_: methods.controllers.pid
form: backward
terms: PD

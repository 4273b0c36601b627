_target_: methods.controllers.pid
form: backward            # backward | velocity | filtered
terms: PI
initial_params: {KP: 0.45, KI: 0.2}

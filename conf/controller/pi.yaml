_target_: methods.controllers.pid
form: backward            # backward | velocity | filtered
terms: PI

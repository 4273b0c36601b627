_target_: pipeline.signals.Step
amplitude: 1.0
start: 0.0
duration: 30.0
offset: 0.0

_target_: pipeline.signals.Sinusoid
amplitude: 1.0
period: 2.0
phase: 0.0                # degrees
start: 0.0
duration: 10.0
offset: 0.0

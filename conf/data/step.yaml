_target_: pipeline.data.sources.Step
amplitude: 1.0
start: 0.0
duration: 30.0
offset: 0.0
filter: null              # a transfer function the signal is filtered with (about its offset)

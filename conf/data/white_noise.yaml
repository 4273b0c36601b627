_target_: pipeline.data.sources.WhiteNoise
amplitude: 1.0            # standard deviation
seed: ${seed}
start: 0.0
duration: 30.0
offset: 0.0
filter: null              # a transfer function the signal is filtered with (about its offset)

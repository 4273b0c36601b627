# Broadband binary input for open-loop VRFT (acquire.loop=open).
_target_: pipeline.data.sources.PRBS
amplitude: 1.0
hold: 10                  # samples per bit
seed: ${seed}
start: 0.0
duration: 30.0
offset: 0.0
filter: null              # a transfer function the signal is filtered with (about its offset)

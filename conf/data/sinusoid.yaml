# Defaults: Case 1 of the M-VRFT-D paper (15° amplitude, 2 s period, N = 2000 at 1 ms).
_target_: pipeline.data.sources.Sinusoid
amplitude: 15.0
period: 2.0
phase: 0.0                # degrees
start: 0.0
duration: 2.0
offset: 0.0
filter: null              # a transfer function the signal is filtered with (about its offset)

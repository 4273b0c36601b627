# A column of a CSV file (with a time column t) replayed into a simulated plant: a logged reference
# (closed loop) or input (open loop, data.column=u).
#   python -m pipeline plant=g1 data=file data.path=run1.csv
_target_: pipeline.data.sources.FileSignal
path: null
column: r
resample: false           # true: interpolate onto the plant's sampling time when the file's differs
amplitude: 1.0            # a factor on the column
duration: null            # null: the whole file (after start)
start: 0.0                # seconds of the offset alone before the file plays
offset: 0.0
filter: null

# A recorded experiment: CSV with columns t, r, u, y (optionally y_iv), no simulator.
#   python -m pipeline plant=recorded plant.path=data/run1.csv
defaults:
  - /data@_global_.data: recorded         # the data come from plant.path
  - /controller@_global_.controller: pid

_target_: plants.recorded.RecordedPlant
path: null
name: null
loop: closed              # how the data was taken (closed loop with the initial controller, or open)

# A recorded experiment: a CSV with columns t, r, u, y (optionally y_iv, run); no simulator.
#   python -m pipeline plant=recorded plant.path=examples/g1_step.csv   (a sample made by the pipeline)
defaults:
  - override /data@_global_.data: null      # the data come from plant.path
  - _self_

_target_: pipeline.data.recorded.RecordedData
path: null
name: null                # default: the file's stem
loop: closed              # how the data was taken (closed loop with the initial controller, or open)
initial_params: null      # gains of the controller that took the data, e.g. {KP: 0.6, KI: 0.38, KD: 0.24};
                          # null: the sidecar <file>.json's, else unknown

# One run: plant + data source + controller + method + optimiser, composed by Hydra.
#   python -m pipeline                                         (Case 1 of the M-VRFT-D paper: the loaded USM)
#   python -m pipeline plant=g1                                (VRFT on the V-Tiger paper's G1)
#   python -m pipeline -m plant=g1,g2,g3 method=vrft          (sweep; add hydra/launcher=joblib)
#   python -m pipeline -m experiment=table1                    (a paper's table as one sweep)
defaults:
  # The generic choices. A plant overrides those that do not suit it (the USM: a sinusoid, the
  # velocity PID of its paper and M-VRFT-D), a method its optimiser; the command line overrides all.
  - data: step
  - controller: pid
  - optimiser: least_squares
  - method: vrft
  - plant: usm_load
  - _self_
  - experiment: null      # paper presets (conf/experiment/), e.g. experiment=table1
  - case: null            # the cases of a preset (conf/case/), set by its sweep
  - override hydra/sweeper: ddtune   # Hydra's basic sweeper, checking one job per shape before a batch

# Feeds every seed (plant noise, broadband data, optimiser) unless a group sets its own.
seed: 0

acquire:
  loop: closed            # closed: initial controller in the loop; open: u = the data signal
  # Gains of the initial controller, named as in the controller group, e.g. {KP: 4, KI: 0.1, KD: 1}.
  # null: the controller group's own initial_params.
  initial_params: null
  warmup_s: 0.0           # run the loop this long at r(0) first (reach an operating point), record after
  repeats: 1              # repeated runs with independent noise (for prefilter average_repeats)
  dry_run: false          # true: print the planned experiment (duration, input range, limits) and stop

validate:
  reference: null         # a data-source config for the validation run; null: the experiment's own
  repeats: 1              # average this many validation runs (time-synchronous), like acquire.repeats
  # The tuned loop predicted from the data alone, with bands: auto (periodic reference: periodic
  # virtual response; a step: V-Tiger's; else an output-error model), virtual, periodic, spectral,
  # parametric, none. Compared with the simulator's truth where there is one.
  predictor: auto

tracking:
  enabled: true
  uri: null               # a tracking server; the environment variable MLFLOW_TRACKING_URI wins
  root: null              # embedded store folder; null: <launch folder>/outputs
  experiment: ddtune
  required: false         # true: a job that cannot be tracked (server down, store unusable) exits 1
  ui_url: null            # the MLflow UI the links open (mlflow ui --port 5001: http://127.0.0.1:5001)

plots: true              # false: no PNG figures (large sweeps)
artifacts: all           # minimal: summary.json and controller.json only (thousand-job studies)
strict: false            # true: a completed run whose verdict is not "improved" exits 1
fail_on: []              # verdicts that make a completed run exit 1, e.g. [unstable, suspect]

hydra:
  help:
    app_name: ddtune
    template: |-
      ddtune: tune a controller (PID or any controller linear in its parameters) from one
      input/output experiment of a plant, with no model, and record the run (its folder and MLflow).

      python -m pipeline [GROUP=OPTION ...] [KEY=VALUE ...]      one run
      python -m pipeline -m KEY=A,B [KEY=C,D ...]                 a sweep (one job per combination)

      Examples:
        python -m pipeline                                        Case 1 of the M-VRFT-D paper (USM, brake on)
        python -m pipeline plant=g1 method=vrft                   VRFT of a PID on G1 of the V-Tiger paper
        python -m pipeline plant=tf 'plant.num=[2]' 'plant.den=[10,7,1]' method=frit   your own transfer function
        python -m pipeline plant=recorded plant.path=examples/g1_step.csv    your own logged experiment (CSV)
        python -m pipeline -m experiment=table1                   Table 1 of the M-VRFT-D paper (21 jobs)
        python -m pipeline plant=wood_berry controller=pi_full    multivariable VRFT of a full PI (2 x 2 column)

      Groups (GROUP=OPTION; the options are the YAML files of conf/GROUP):
      $APP_CONFIG_GROUPS
      Run keys: seed, plots, artifacts, strict, fail_on, acquire.*, validate.*, tracking.*
      (-c job prints the composed config; --cfg job --package plant prints one group.)
      Results: outputs/runs/<date>/<time>/ and outputs/mlflow.db (mlflow ui --backend-store-uri sqlite:///outputs/mlflow.db).
      Manual: docs/index.md (configuration, methods, outputs, errors, sweeps).
  job:
    name: pipeline
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [tracking.root, tracking.uri, tracking.experiment, tracking.ui_url]
  run:
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${ddtune.job_dirname:${hydra.job.override_dirname}}
  callbacks:
    pipeline:
      _target_: pipeline.tracking.callbacks.PipelineCallback

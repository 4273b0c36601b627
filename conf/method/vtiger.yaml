# V-Tiger (the V-Tiger paper): minimise the virtual 2 % settling time of the closed loop computed
# from one step experiment, under overshoot and gain/phase-margin constraints, by PSO.
defaults:
  - override /optimiser@_global_.optimiser: pso
  - _self_

_target_: methods.vtiger.method.VTiger
max_overshoot_pct: 3.0
min_gain_margin_db: 3.0
min_phase_margin_deg: 20.0
min_zero_decay: 0.001         # zeros of K(theta) decay at least this fast, rad/s (A4)
hold: 0                       # lengthen the periodic extension by holding the final values hold x N samples
open_loop_unstable_poles: 0   # for the Nyquist check when G is unstable
bounds: null                  # {lb, ub}; null: search_range x the initial gains
search_range: [0.0, 2.0]      # the paper: 0 to twice the ZN gains
require_steady_state: false   # true: refuse data whose ends are not steady (A6) instead of warning
rest_tolerance: 1.0e-3        # refuse candidates not back at rest at the end of the period (wrap-around)
max_frf_error: null           # repeated runs: margins only where G's relative error (from the runs) is below this
steady_window_s: null         # noisy data: anchor eq (3) on the mean of this steady final stretch (s); null: eq (3)
length_s: null                # use only the first length_s seconds of the step data (paper Fig. 5); null: all
prefilter: []

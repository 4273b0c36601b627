# @package _global_
# Table 1 of the M-VRFT-D paper: seven cases x {VRFT, M-VRFT, M-VRFT-D} on the loaded USM.
#   python -m pipeline -m experiment=table1                     (add hydra/launcher=joblib for 2 workers)
#   ddtune-report table1 --sweep latest
defaults:
  - override /plant: usm_load
  - override /method: mvrft_d

hydra:
  sweeper:
    params:
      case: case1,case2,case3,case4,case5,case6,case7
      method: vrft,mvrft,mvrft_d

# The paper's reference model for every method (Cases 2 and 3 change its denominator).
method:
  reference_model:
    num: [1.0e-6, 2.0e-3, 1.0]
    den: [2.5e-5, 1.0e-2, 1.0]
    ts: null

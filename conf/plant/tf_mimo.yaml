# Any square matrix of transfer functions, rows = outputs, columns = inputs: each element
# {num, den} in descending powers of s (or with ts: in z), an optional delay_s (a whole number of
# samples), or 0 for none. Multivariable: method=vrft with controller=pi_diagonal | pi_full.
#   python -m pipeline plant=tf_mimo 'plant.tf=[[{num:[1],den:[10,1]},{num:[0.3],den:[5,1]}],[{num:[0.2],den:[8,1]},{num:[2],den:[12,1]}]]'
defaults:
  - override /controller@_global_.controller: pi_diagonal
  - override /data@_global_.data: prbs_mimo
  - _self_

_target_: plants.mimo.MIMOPlant
name: tf_mimo
tf:
  - [{num: [1.0], den: [10.0, 1.0]}, {num: [0.3], den: [5.0, 1.0], delay_s: 2.0}]
  - [{num: [0.2], den: [8.0, 1.0], delay_s: 1.0}, {num: [2.0], den: [12.0, 1.0]}]
sample_time: 1.0
noise_std: 0.0            # on each output (or a list, one per output)
seed: ${seed}
discretisation: zoh
time_unit: s

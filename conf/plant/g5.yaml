# G5(s) = 44.45/((1+17.12s)(1+0.1657s)^5): eq (17) of v-tiger-virtual-time-response.txt,
# ZOH-discretised at the sampling time. Noise, saturation and quantisation are off by default.
defaults:
  - /data@_global_.data: step             # the V-Tiger experiment: a step with the ZN PID
  - /controller@_global_.controller: pid

_target_: plants.linear.LinearPlant
name: g5
num: [44.45]
den: [0.00213853470442161, 0.0646552313813856, 0.7826506094972, 4.74604649193, 14.4584849, 17.9485, 1]
ts: null
sample_time: 0.01
discretisation: zoh
noise_std: 0.0
seed: ${seed}
input_limits: null
input_quantum: null
output_quantum: null

# G8(s) = 2.4/((1+0.3735s)(1+0.27315s)^5): eq (20) of v-tiger-virtual-time-response.txt,
# ZOH-discretised at the sampling time. Noise, saturation and quantisation are off by default.
defaults:
  - /data@_global_.data: step             # the V-Tiger experiment: a step with the ZN PID
  - /controller@_global_.controller: pid

_target_: plants.linear.LinearPlant
name: g8
num: [2.4]
den: [0.000567932380292207, 0.0119165484918257, 0.103953149732573, 0.48247153034625, 1.25621685, 1.73925, 1]
ts: null
sample_time: 0.01
discretisation: zoh
noise_std: 0.0
seed: ${seed}
input_limits: null
input_quantum: null
output_quantum: null

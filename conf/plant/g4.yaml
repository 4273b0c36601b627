# G4(s) = 2.57/(s(1+0.1625s)^5): eq (16) of v-tiger-virtual-time-response.txt,
# ZOH-discretised at the sampling time. Noise, saturation and quantisation are off by default.
defaults:
  - /data@_global_.data: step             # the V-Tiger experiment: a step with the ZN PID
  - /controller@_global_.controller: pid

_target_: plants.linear.LinearPlant
name: g4
num: [2.57]
den: [0.000113309631347656, 0.0034864501953125, 0.04291015625, 0.2640625, 0.8125, 1, 0]
ts: null
sample_time: 0.01
discretisation: zoh
noise_std: 0.0
seed: ${seed}
input_limits: null
input_quantum: null
output_quantum: null

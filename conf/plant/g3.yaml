# G3(s) = 130(3s+2)/((s+1)(5s+2)(4s+1)(s+4)): eq (15) of v-tiger-virtual-time-response.txt,
# ZOH-discretised at the sampling time. Noise, saturation and quantisation are off by default.
defaults:
  - /data@_global_.data: step             # the V-Tiger experiment: a step with the ZN PID
  - /controller@_global_.controller: pid

_target_: plants.linear.LinearPlant
name: g3
num: [390.0, 260.0]
den: [20, 113, 147, 62, 8]
ts: null
sample_time: 0.01
discretisation: zoh
noise_std: 0.0
seed: ${seed}
input_limits: null
input_quantum: null
output_quantum: null

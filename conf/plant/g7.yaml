# G7(s) = 3.625/((1+1.0925s)(1+0.2114s)^5): eq (19) of v-tiger-virtual-time-response.txt,
# ZOH-discretised at the sampling time. Noise, saturation and quantisation are off by default.
defaults:
  - /data@_global_.data: step             # the V-Tiger experiment: a step with the ZN PID
  - /controller@_global_.controller: pid

_target_: plants.linear.LinearPlant
name: g7
num: [3.625]
den: [0.000461260600969291, 0.0113318706664718, 0.113199436292208, 0.58271238844, 1.6016721, 2.1495, 1]
ts: null
sample_time: 0.01
discretisation: zoh
noise_std: 0.0
seed: ${seed}
input_limits: null
input_quantum: null
output_quantum: null

# G6(s) = 10.422/((1+3.848s)(1+0.17687s)^5): eq (18) of v-tiger-virtual-time-response.txt,
# ZOH-discretised at the sampling time. Noise, saturation and quantisation are off by default.
defaults:
  - /data@_global_.data: step             # the V-Tiger experiment: a step with the ZN PID
  - /controller@_global_.controller: pid

_target_: plants.linear.LinearPlant
name: g6
num: [10.422]
den: [0.000666048634794111, 0.0190018517827304, 0.217803879977558, 1.25909995732903, 3.715808769, 4.73235, 1]
ts: null
sample_time: 0.01
discretisation: zoh
noise_std: 0.0
seed: ${seed}
input_limits: null
input_quantum: null
output_quantum: null

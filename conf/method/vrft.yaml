# Standard VRFT (section 2 of mvrft-d-deadzone-usm.txt): least squares on L u = C(theta) L ebar.
defaults:
  - /optimiser@_global_.optimiser: least_squares

_target_: methods.vrft.VRFT
reference_model:          # M(s) = 1/(s + 1)^2, ZOH-discretised at the data's sampling time
  num: [1.0]
  den: [1.0, 2.0, 1.0]
  ts: null                # null: continuous (s); seconds: discrete (z), e.g. num=[0.2] den=[1,-0.8] ts=0.01
  discretisation: zoh
  inverse: causal         # causal: refuse M with zeros outside the unit circle; noncausal: stable inverse
filter: m1m               # none | m1m (= M(1-M)) | optimal (= (1-M) M W / sqrt(Phi_u)) | {num, den}
instrument: none          # none | repeat (instruments from a second experiment, independent noise)
weight: null              # W of the optimal filter
ar_order: 10              # AR order of the Phi_u estimate (optimal filter)
bounds: null              # {lb: {KP: 0, ...}, ub: {...}} -> bounded least squares
prefilter: []             # e.g. [remove_offset, {name: lowpass, cutoff_hz: 5}]

# A PRBS on each input of a multivariable plant (Uncorrelated experiment), each from its own stream
# (the inputs uncorrelated, applied together); held for hold samples.
defaults:
  - prbs
  - _self_

duration: 1000.0
hold: 10

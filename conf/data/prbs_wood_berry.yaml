# A PRBS on each input of a multivariable plant (Wood-Berry experiment), each from its own stream
# (the inputs uncorrelated, applied together); held for hold samples.
defaults:
  - prbs
  - _self_

duration: 2000.0
hold: 8

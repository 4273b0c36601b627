# a0 + a1 z^-1 + ... + a_order z^-order
_target_: methods.controllers.fir
order: 2
prefix: a

# A co-simulation FMU (FMI 2.0), stepped one sample at a time through FMPy (plants/fmu.py): the
# FMU holds the physics; the actuator and sensor around it are these keys.
#   python -m pipeline plant=fmu plant.path=motor.fmu plant.input=u plant.output=speed plant.sample_time=0.01
_target_: plants.fmu.FMUPlant
path: null                # the .fmu file (relative to the launch folder), or example:dc_motor | example:tank
input: null               # the FMU's input variable (Real, causality input): u
output: null              # the FMU's output variable (Real, causality output): y
sample_time: null         # communication step = sampling time, s
parameters: null          # {name: value} of the FMU's parameters, set before initialisation
start_values: null        # {name: value} of other start values (an input's, a state's)
input_unit: null          # the unit expected of the input; checked against the FMU's (null: the FMU's)
output_unit: null         # the unit expected of the output; checked against the FMU's
input_limits: null        # [lo, hi] of the actuator: u is clipped to it
input_bits: 0             # actuator resolution over input_limits (0: none)
input_delay: 0            # samples from computing u(k) to applying it
noise_std: 0.0            # white measurement noise, output unit
output_range: null        # [lo, hi] of the sensor
output_bits: 0            # sensor resolution over output_range (0: none)
seed: ${seed}
name: null                # default: the FMU's model name
reference_model: null     # {num, den} M that methods with reference_model: auto take (an FMU has no linear model)

"""The foundations every method, plant and pipeline stage builds on; imports only libraries.

Errors that name the config key at fault and the one family of config-value checks
(:mod:`methods.core.checks`), discrete transfer functions, the :class:`Experiment` data record,
controllers linear in their parameters, reference models, dead zones, bounds, the problem a solver
solves, the records a tuning hands on (:class:`TuningResult`, :class:`LoopController`,
:class:`Prediction`, :class:`OnlineTrace`), the run's random streams, and the loop and step
analysis shared by the methods and the validate stage.
"""

from methods.core import checks
from methods.core.analysis import (
    characteristic_polynomial,
    closed_loop_poles,
    frequency_margins,
    loop_margins,
    nyquist_encirclements,
    require_stabilising,
    stable_polynomials,
    zeros_inside,
)
from methods.core.bounds import Bounds, interval
from methods.core.controllers import LinearController, basis, fir, pid
from methods.core.deadzone import DeadZoneCompensator, compensate, dead_zone
from methods.core.errors import ConfigError, DataError, UserError, one_line
from methods.core.experiment import Experiment
from methods.core.problem import PENALTY, BatchCost, Problem, Regression, check_excitation, finite_costs
from methods.core.reference import ReferenceModel
from methods.core.results import LoopController, OnlineTrace, Prediction, TuningResult
from methods.core.seeds import Streams
from methods.core.step import steady_state_problems, step_figures, step_index, step_info
from methods.core.transfer import DiscreteTF, FilterState, discretise, tf_from_config

__all__ = [
    "PENALTY", "BatchCost", "Bounds", "ConfigError", "DataError", "DeadZoneCompensator", "DiscreteTF", "Experiment",
    "FilterState", "LinearController", "LoopController", "OnlineTrace", "Prediction", "Problem", "ReferenceModel",
    "Regression", "Streams", "TuningResult", "UserError", "basis", "characteristic_polynomial", "check_excitation",
    "checks", "closed_loop_poles", "compensate", "dead_zone", "discretise", "finite_costs", "fir",
    "frequency_margins", "interval", "loop_margins", "nyquist_encirclements", "one_line", "pid",
    "require_stabilising", "stable_polynomials", "steady_state_problems", "step_figures", "step_index", "step_info",
    "tf_from_config", "zeros_inside",
]

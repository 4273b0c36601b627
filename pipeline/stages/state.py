"""What the stages of one run have produced so far (a failed run records what it has)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from methods.core.controllers import LinearController
from methods.core.experiment import Experiment
from methods.core.results import TuningResult
from pipeline.stages.mimo import MIMORun
from pipeline.stages.validate import Validation

__all__ = ["JobState"]


@dataclass
class JobState:
    """The outputs of acquire, prefilter, tune and validate, filled as they run.

    Attributes
    ----------
    raw, data : Experiment or None
        The initial experiment as acquired, and as the method saw it (after the prefilter).
    controller, theta0 : LinearController, ndarray or None
        The controller parameterisation and the initial controller's gains (None: unknown).
    result : TuningResult or None
    validation : Validation or None
    timings : dict
        ``acquire_time_s``, ``validate_time_s``, ``total_time_s``.
    notes : list of str
        What the user should know (composition's choices, unknown initial gains, ...).
    input_range, units, shaded, dead_zone, linear
        The plant's actuator limits, (output, input) units, intervals to shade (plots, verdict),
        whether it has an input dead zone (the verdict's "hardly moves" check names it) and whether
        it is linear (the verdict counts a missed prediction only then).
    method_name : str
    """

    raw: Experiment | None = None
    data: Experiment | None = None
    controller: LinearController | None = None
    theta0: np.ndarray | None = None
    result: TuningResult | None = None
    validation: Validation | None = None
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    input_range: tuple[float, float] | None = None
    method_name: str = ""
    units: tuple[str, str] = ("", "")
    shaded: list[tuple[float, float, str]] = field(default_factory=list)
    dead_zone: bool = False
    linear: bool = True
    #: a multivariable plant's run (:mod:`pipeline.stages.mimo`), in place of raw … validation
    mimo: MIMORun | None = None
    #: the samples of a loop that an error or interrupt stopped (r, u, y), and the sampling time
    partial: dict[str, np.ndarray] | None = None
    ts: float | None = None

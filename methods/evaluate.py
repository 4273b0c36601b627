"""No tuning (``method=none``): evaluate a given controller with the same experiment and validation.

The gains are ``method.params`` (named as in the controller group), or the initial controller's
when they are null, so a hand-tuned or published controller goes into the same tables as the
tuned ones. Every parameter is fixed (lb = ub): no solver searches anything.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from methods.base import OfflineMethod, ReferenceModelMixin
from methods.core import checks
from methods.core.bounds import Bounds
from methods.core.deadzone import DeadZoneCompensator
from methods.core.errors import ConfigError
from methods.core.problem import Problem
from methods.core.results import LoopController, TuningResult


class Evaluate(ReferenceModelMixin, OfflineMethod):
    """Evaluate given gains (``method=none``).

    Parameters
    ----------
    reference_model : mapping or None
        M of J = Σ(y − M r)² (as for the tuning methods); None: no J.
    params : mapping, optional
        The controller's gains by name; None: the initial controller's (``acquire.initial_params``).
    compensator_a : float, optional
        A dead-zone compensator D̂_a after the controller, degrees.
    """

    name = "none"
    criterion = ""

    def __init__(self, reference_model: Mapping[str, Any] | None, params: Mapping[str, float] | None = None,
                 compensator_a: float | None = None):
        self.params = None if params is None else dict(params)
        self.reference_model = reference_model
        self.compensator_a = checks.optional(checks.nonnegative, compensator_a, "compensator_a", unit="degrees")

    def reference_tf(self, ts):
        return None if self.reference_model is None else super().reference_tf(ts)

    def problem(self, data, controller, theta0) -> Problem:
        if self.params is not None:
            theta = controller.check_theta(self.params, key="method.params")
        elif theta0 is not None and np.any(theta0):
            theta = np.asarray(theta0, dtype=float)
        else:
            raise ConfigError("method.params", "method=none evaluates given gains: set method.params (or the "
                                               "initial controller's gains)")
        return Problem(self.name, controller.names, theta, bounds=Bounds(theta, theta), controller=controller)

    def result(self, problem, solution) -> TuningResult:
        comp = DeadZoneCompensator(self.compensator_a) if self.compensator_a else None
        x = problem.controller.tf(solution.x)
        result = self.tuned(problem, solution, loop=LoopController(x, compensator=comp), cost=float("nan"),
                            notes=("method=none: the given gains, not tuned",))
        return replace(result, history=np.zeros(0), n_evals=0)

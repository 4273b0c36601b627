"""What the non-convex criteria of both papers share: the reference model, bounds, the dead-zone
parameter a of x = [θ, a], and C⁻¹(z, θ) applied to a population of candidates at once.

The criteria themselves are :mod:`methods.mvrft` (M-VRFT, M-VRFT-D, VRFT-D; the M-VRFT-D paper) and
:mod:`methods.frit` (FRIT, FRIT-D; the FRIT-RLS paper). A candidate whose C⁻¹ is unstable (zeros of
C outside the unit circle) gets a finite penalty.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import signal

from methods.base import OfflineMethod, ReferenceModelMixin
from methods.core.analysis import stable_polynomials
from methods.core.bounds import Bounds, interval
from methods.core.controllers import LinearController
from methods.core.deadzone import DeadZoneCompensator, dead_zone
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.problem import PENALTY, BatchCost, Problem
from methods.core.reference import ReferenceModel
from methods.core.results import LoopController, TuningResult
from methods.core.transfer import DiscreteTF

if TYPE_CHECKING:
    from methods.optim.base import OptimResult

__all__ = ["CriterionMethod", "Signals", "inverse_responses"]


def inverse_responses(controller: LinearController, theta: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C⁻¹(z, θ) x for each row θ of a population; rows whose C⁻¹ is unstable are NaN.

    ``x`` is one signal (N,) or one signal per candidate (P, N). Returns (responses (P, N), ok (P,)).
    """
    theta = np.atleast_2d(theta)
    nums = controller.numerators(theta)
    ok = stable_polynomials(nums)
    den = controller.denominator
    x = np.broadcast_to(x, (theta.shape[0], x.shape[-1]))
    out = np.full(x.shape, np.nan)
    with np.errstate(all="ignore"):
        for i in np.flatnonzero(ok):
            out[i] = signal.lfilter(den, nums[i], x[i])
    return out, ok


@dataclass(frozen=True, eq=False)
class Signals:
    """The data as the criteria see it, on the grid of r̄ (see :mod:`methods.core.reference`)."""

    m: ReferenceModel
    f: DiscreteTF | None  # the data filter F (section 3), or None
    u: np.ndarray  # u₀
    y: np.ndarray  # y₀ (filtered by F)
    e_bar: np.ndarray  # ē = r̄ − y₀
    r_bar: np.ndarray


class CriterionMethod(ReferenceModelMixin, OfflineMethod):
    """What the non-convex criteria of both papers share: M, bounds and, for the dead-zone forms,
    the extra parameter a of x = [θ, a] (``a0``, ``a_bounds``).

    Subclasses set :attr:`name`, :attr:`criterion`, :attr:`dead_zone` and write :meth:`signals`
    and :meth:`batch_cost`.
    """

    name = "criterion"
    #: True for the forms with dead-zone compensation (x = [θ, a]).
    dead_zone = False

    def __init__(self, reference_model: Mapping[str, Any], bounds: Mapping[str, Any] | None = None,
                 a0: float = 10.0, a_bounds: Any = (0.0, 90.0)):
        self.reference_model = reference_model
        self.bounds = bounds
        self.a0 = float(a0)
        self.a_bounds = a_bounds

    def resolve_bounds(self, controller: LinearController) -> Bounds | None:
        """``method.bounds`` on all of x, else the controller's gain box (plus ``method.a_bounds`` for a)."""
        names = self.names(controller)
        if self.bounds is not None:
            return Bounds.from_config(self.bounds, names, key="method.bounds")
        box = controller.bounds
        if not self.dead_zone:
            return box
        if box is None:  # (a_bounds would be left out, and the dead zone searched unbounded: a < 0 is no dead zone)
            raise ConfigError("method.a_bounds", f"{self.name} searches the dead zone a within method.a_bounds beside "
                                                 "a box of the gains, and the controller gives none: give "
                                                 "controller.bounds (or method.bounds on all of x)")
        return box.append(*interval(self.a_bounds, "method.a_bounds", "[lo, hi] in degrees"))

    def names(self, controller: LinearController) -> tuple[str, ...]:
        return controller.names + (("a",) if self.dead_zone else ())

    @abstractmethod
    def signals(self, data: Experiment, controller: LinearController) -> Signals:
        """The data as the criterion sees it."""

    @abstractmethod
    def batch_cost(self, sig: Signals, controller: LinearController) -> BatchCost:
        """The criterion of a population x = [θ, (a)] of shape (P, n) → costs (P,)."""

    def inverse_of_input(self, x: np.ndarray, u: np.ndarray, controller: LinearController,
                         f: DiscreteTF | None = None) -> tuple[np.ndarray, np.ndarray]:
        """C⁻¹(θ) F D_a(u) for each candidate row x = [θ, (a)], and which rows have a stable C⁻¹.

        The dead zone is applied only by the dead-zone forms; F (if any) after it.
        """
        n_theta = controller.n_params
        if self.dead_zone:
            w = dead_zone(u[None, :], x[:, n_theta:n_theta + 1])  # D_a(u₀), one row per candidate (eq 2)
            if f is not None:
                w = f.filter(w, axis=-1)
        else:
            w = u if f is None else f.filter(u)
        return inverse_responses(controller, x[:, :n_theta], w)

    def problem(self, data, controller, theta0) -> Problem:
        bounds = self.resolve_bounds(controller)
        if self.dead_zone and bounds is not None and bounds.lb[-1] < 0:
            raise ConfigError("method.a_bounds" if self.bounds is None else "method.bounds.lb",
                              f"the dead-zone bound must be non-negative, got a >= {bounds.lb[-1]}")
        theta0 = np.asarray(theta0, dtype=float)
        x0 = np.append(theta0, self.a0) if self.dead_zone else theta0
        sig = self.signals(data, controller)
        return Problem(self.name, self.names(controller), x0, bounds=bounds, cost=self.batch_cost(sig, controller),
                       x0_key={"a": "method.a0"}, controller=controller)

    def result(self, problem: Problem, solution: OptimResult) -> TuningResult:
        """θ (and â: the compensator D̂_â after the controller, for the dead-zone forms)."""
        if solution.cost >= PENALTY:
            raise DataError("method", "every candidate had an unstable C^-1 or a non-finite cost")
        controller = problem.controller
        assert controller is not None  # (set by problem())
        x = np.asarray(solution.x, dtype=float)
        metrics = {f"J_{self.name}": float(solution.cost), "n_evals": float(solution.n_evals),
                   "n_iter": float(solution.n_iter)}
        compensator = None
        if self.dead_zone:
            compensator = DeadZoneCompensator(float(x[-1]))
            metrics["a_hat"] = float(x[-1])
        return self.tuned(problem, solution, metrics=metrics,
                          loop=LoopController(controller.tf(x[: controller.n_params]), compensator=compensator))

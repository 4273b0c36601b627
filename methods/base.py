"""The method interface (estimator pattern) and the result every method returns.

A method sees only data: an :class:`~pipeline.experiment.Experiment`, the controller
parameterisation and an optimiser. It never simulates the plant.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from methods.controllers import LinearController
from methods.transfer import DiscreteTF


@dataclass(frozen=True, eq=False)
class TuningResult:
    """What the tune stage hands to validate and record.

    Attributes
    ----------
    method : str
        Name of the method.
    controller : LinearController
        The parameterisation; with :attr:`theta` it gives the tuned controller.
    theta : ndarray
        Tuned parameters (controller parameters first, then method extras such as a dead zone).
    names : tuple of str
        Names of :attr:`theta`.
    cost : float
        Final value of the method's criterion.
    history : ndarray
        Best criterion value per optimiser iteration.
    n_evals : int
        Number of criterion evaluations.
    tune_time_s : float
        Wall time of the tune stage.
    metrics : dict
        Method-specific scalar figures (logged as metrics).
    extras : dict
        Anything else a later stage or plot may use (arrays, a compensator, a trajectory).
    """

    method: str
    controller: LinearController
    theta: np.ndarray
    names: tuple[str, ...]
    cost: float
    history: np.ndarray
    n_evals: int
    tune_time_s: float
    metrics: dict[str, float] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def params(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.names, self.theta)}

    @property
    def controller_theta(self) -> np.ndarray:
        return self.theta[: self.controller.n_params]

    @property
    def controller_tf(self) -> DiscreteTF:
        return self.controller.tf(self.controller_theta)

    def to_dict(self) -> dict[str, Any]:
        """JSON form of the tuned controller (the ``controller.json`` artifact)."""
        out = self.controller.to_dict(self.controller_theta)
        out["method"] = self.method
        out["params"] = self.params
        out["cost"] = float(self.cost)
        comp = self.extras.get("compensator")
        if comp is not None and hasattr(comp, "to_dict"):
            out["compensator"] = comp.to_dict()
        return out


Progress = Callable[[int, float], None]


class Method(ABC):
    """Base class of the tuning methods.

    Subclasses set :attr:`name` and implement :meth:`tune`.
    """

    name = "method"
    #: True if the method needs a second experiment with independent noise (``Experiment.y_iv``).
    requires_instrument = False

    @abstractmethod
    def tune(self, data, controller: LinearController, optimiser, theta0: np.ndarray,
             progress: Progress | None = None) -> TuningResult:
        """Tune ``controller`` on ``data`` and return the result."""

    def reference_tf(self, ts: float) -> DiscreteTF | None:
        """The reference model M at ``ts`` (validate computes J = Σ(y − M r)² with it)."""
        return None

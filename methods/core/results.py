"""The records a tuning hands on: the tuned loop, its data-based prediction, an online run's course
and the tuning result that validate and record read.

They are plain frozen data, shared by the methods (which build them), the predictors (which build
a :class:`Prediction`) and the pipeline (which reads them): no layer above the core defines them,
so none has to import another to know what a result is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from methods.core.controllers import LinearController
from methods.core.deadzone import DeadZoneCompensator
from methods.core.transfer import DiscreteTF

__all__ = ["LoopController", "OnlineTrace", "Prediction", "TuningResult"]


@dataclass(frozen=True, eq=False)
class LoopController:
    """The tuned controller as it goes into the loop: u = C_r(z) r − C_y(z) y, then the compensator.

    Attributes
    ----------
    feedback : DiscreteTF
        C_y; for a 1-DOF loop the controller C on e = r − y.
    reference : DiscreteTF or None
        C_r of a 2-DOF loop; None for a 1-DOF loop (C_r = C_y).
    compensator : DeadZoneCompensator or None
        A dead-zone compensator D̂_a after the controller.
    """

    feedback: DiscreteTF
    reference: DiscreteTF | None = None
    compensator: DeadZoneCompensator | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.reference is not None:
            out["reference_filter"] = self.reference.to_dict()
            out["feedback_filter"] = self.feedback.to_dict()
        if self.compensator is not None:
            out["compensator"] = self.compensator.to_dict()
        return out


@dataclass(frozen=True, eq=False)
class Prediction:
    """A prediction of the tuned loop from the experiment's data alone (never from a simulator).

    Attributes
    ----------
    figures : dict
        ``overshoot_pct``, ``settling_time_s``, ``rise_time_s``, ``u_peak`` (of a unit step),
        ``gain_margin_db``, ``phase_margin_deg`` and their crossover frequencies (those that
        could be predicted).
    bands : dict
        ``figure -> (lo, hi)``: where the data puts each figure (its uncertainty).
    y, u : ndarray or None
        The predicted output and input of the experiment's step on the data's time grid from
        sample ``start`` on, on the scale of the data the method saw (after the prefilter).
    source : str
        How it was computed.
    unknown : tuple of str
        Figures the data cannot tell (a crossover where the data has no excitation).
    notes : tuple of str
        What the prediction can and cannot know (a nonlinearity, the band the data covers).
    start : int
        The sample of the data where ``y`` and ``u`` begin.
    stable : bool or None
        Whether the predicted closed loop is stable (None: the predictor cannot tell).
    step_y, step_u : ndarray or None
        The predicted response to a unit step from rest, from the step on at the data's sampling
        time, as far as the data covers it (what validate compares with the simulator's truth).
    cost_window : (int, int) or None
        The samples [a, b) of the record over which ``J`` and ``J0`` of ``figures`` are predicted.
    """

    figures: Mapping[str, float]
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    source: str = ""
    bands: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    unknown: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    start: int = 0
    stable: bool | None = None
    step_y: np.ndarray | None = None
    step_u: np.ndarray | None = None
    cost_window: tuple[int, int] | None = None


@dataclass(frozen=True, eq=False)
class OnlineTrace:
    """The course of an online tuning run.

    Attributes
    ----------
    gains : ndarray (N, n)
        The implemented gains at every sample.
    sse_periods : ndarray
        Σ (y − M r)² per period of ``period_s``.
    period_s : float
    sse_frozen : ndarray or None
        The same for the loop with the gains frozen at θ(0), when it was run beside.
    """

    gains: np.ndarray
    sse_periods: np.ndarray
    period_s: float
    sse_frozen: np.ndarray | None = None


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
    loop : LoopController
        How the tuned controller goes into the loop (validate closes it so).
    cost : float
        Final value of the method's criterion.
    history : ndarray
        Best criterion value per solver iteration.
    n_evals : int
        Number of criterion evaluations.
    tune_time_s : float
        Wall time of the tune stage (set by the stage).
    metrics : dict
        Method-specific scalar figures (logged as metrics).
    notes : tuple of str
        What the user should know about the result (in ``summary.json``'s notes).
    prediction : Prediction or None
        The method's own data-based prediction of the tuned loop (V-Tiger's virtual response).
    trace : OnlineTrace or None
        The course of an online tuning run.
    series : dict
        Per-step figures logged as MLflow step metrics (name → values).
    criterion : str
        What :attr:`cost` and :attr:`history` measure (the method's own criterion), for labels.
    """

    method: str
    controller: LinearController
    theta: np.ndarray
    names: tuple[str, ...]
    loop: LoopController
    cost: float
    history: np.ndarray
    n_evals: int
    tune_time_s: float = 0.0
    metrics: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    prediction: Prediction | None = None
    trace: OnlineTrace | None = None
    series: dict[str, Sequence[float]] = field(default_factory=dict)
    criterion: str = "cost"

    @property
    def params(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.names, self.theta, strict=True)}

    @property
    def controller_theta(self) -> np.ndarray:
        return self.theta[: self.controller.n_params]

    @property
    def compensator(self) -> DeadZoneCompensator | None:
        return self.loop.compensator

    def to_dict(self) -> dict[str, Any]:
        """JSON form of the tuned controller (the ``controller.json`` artifact)."""
        out = self.controller.to_dict(self.controller_theta)
        out["method"] = self.method
        out["params"] = self.params
        out["cost"] = float(self.cost)
        out.update(self.loop.to_dict())
        return out

"""The two kinds of tuning method and what they hand to the pipeline.

A method sees only data (an :class:`~methods.core.experiment.Experiment`), the controller
parameterisation and, offline, a solver. It never simulates the plant. Two kinds:

* an :class:`OfflineMethod` turns the data into a :class:`~methods.core.problem.Problem`
  (:meth:`OfflineMethod.problem`, the one method a new offline method must write), which a solver
  of ``methods.optim`` solves; :meth:`OfflineMethod.result` turns the solution into a
  :class:`~methods.core.results.TuningResult` (by default: θ = the solution in a 1-DOF loop);
* an :class:`OnlineMethod` provides a :class:`Tuner`, a per-sample controller that adapts its gains
  inside the loop (:meth:`OnlineMethod.tuner`); the pipeline's loop steps it, and the method turns
  the run into a :class:`~methods.core.results.TuningResult` (:meth:`OnlineMethod.result`).

Either may offer :meth:`Method.predict`: the tuned loop's step response and margins computed from
the data alone (by default the virtual response of the V-Tiger paper, eqs 7–9, for step-like
data). The pipeline tells the kinds apart by type, never by attribute names.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from methods.core.controllers import LinearController
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.problem import Problem
from methods.core.reference import ReferenceModel
from methods.core.results import LoopController, Prediction, TuningResult
from methods.core.transfer import DiscreteTF

if TYPE_CHECKING:
    from methods.optim.base import OptimResult, Solver

__all__ = ["Method", "OfflineMethod", "OnlineMethod", "OnlineRun", "Progress", "ReferenceModelMixin", "Tuner"]

Progress = Callable[[int, float], None]


class Method:
    """What both kinds share: a name, the reference model and a data-based prediction."""

    #: The method's name (``summary.json``'s ``method``, the config option's name).
    name = "method"
    #: What the method's cost measures, for labels (``J_V = mean((L u - C L e_bar)^2)``).
    criterion = "cost"

    def reference_tf(self, ts: float) -> DiscreteTF | None:
        """The reference model M at ``ts`` (validate computes J = Σ(y − M r)² with it); None: none."""
        return None

    def predict(self, data: Experiment, result: TuningResult, predictor: str = "auto", seed: Any = None,
                theta0: np.ndarray | None = None, target: np.ndarray | None = None) -> Prediction | None:
        """The tuned loop predicted from ``data`` alone, with bands, or None where the data cannot tell.

        The default suits any linear controller: :func:`methods.predict.predict_loop` (V-Tiger's
        virtual response for a step, its periodic form for a periodic reference, combined figure
        by figure with an output-error model, which reads any data). ``target`` (M r on the
        data's scale) adds the predicted J and J0. (Imported here: the predictors load only in
        runs that predict.)
        """
        from methods.predict import predict_loop

        return predict_loop(data, result, predictor, seed, theta0, target=target)

    def multivariable(self, reference_models: Callable[[Any], tuple[DiscreteTF, ...]]) -> Any:
        """This method for an n × n plant, its M resolved per output by ``reference_models(spec)``
        (the pipeline's ``auto``); refused here: a method is single-input single-output unless it
        says otherwise (VRFT: :class:`methods.vrft_mimo.MultivariableVRFT`)."""
        raise ConfigError("method", f"{self.name} tunes single-input single-output loops; a multivariable plant "
                                    "takes method=vrft (multivariable VRFT)")


class ReferenceModelMixin:
    """Methods with a reference model M (``method.reference_model``)."""

    reference_model: Mapping[str, Any] | DiscreteTF

    def reference(self, ts: float) -> ReferenceModel:
        return ReferenceModel.from_config(self.reference_model, ts)

    def reference_tf(self, ts: float) -> DiscreteTF:
        return self.reference(ts).tf


class OfflineMethod(Method, ABC):
    """A method that tunes from recorded data by building a problem for a solver.

    A new offline method writes :meth:`problem`; :meth:`result` turns the solver's solution into
    the tuned controller (a 1-DOF loop on the solution's controller parameters), and a method with
    more to report overrides it, building its result with :meth:`tuned`.
    """

    #: True if the method needs a second experiment with independent noise (``Experiment.y_iv``).
    requires_instrument = False
    #: True if the method tunes from step-response data only (the pipeline refuses other sources).
    requires_step = False

    @abstractmethod
    def problem(self, data: Experiment, controller: LinearController, theta0: np.ndarray) -> Problem:
        """The tuning problem posed by ``data`` for ``controller``, starting from ``theta0``."""

    def result(self, problem: Problem, solution: OptimResult) -> TuningResult:
        """The tuned controller from the solver's ``solution`` of ``problem``."""
        return self.tuned(problem, solution)

    def tuned(self, problem: Problem, solution: OptimResult, *, loop: LoopController | None = None,
              cost: float | None = None, metrics: Mapping[str, float] | None = None, notes: Iterable[str] = (),
              prediction: Prediction | None = None) -> TuningResult:
        """The :class:`~methods.core.results.TuningResult` of a solution: θ = ``solution.x`` named as
        the problem's parameters, in ``loop`` (default: the controller C(θ) in a 1-DOF loop), with
        the solver's cost, history and evaluation count."""
        controller = problem.controller
        if controller is None:
            raise ValueError(f"{self.name}: the problem names no controller (Problem.controller)")
        x = np.asarray(solution.x, dtype=float)
        if not np.all(np.isfinite(x)):
            gains = ", ".join(f"{k} = {v:g}" for k, v in zip(problem.names, x.tolist(), strict=False))
            raise DataError("method", f"{self.name} produced non-finite gains ({gains}): its criterion is not "
                                      "defined on this data (check the data's scale and excitation)")
        return TuningResult(method=self.name, controller=controller, theta=x, names=problem.names,
                            loop=loop or LoopController(controller.tf(x[: controller.n_params])),
                            cost=float(solution.cost if cost is None else cost), history=np.asarray(solution.history),
                            n_evals=int(solution.n_evals), metrics=dict(metrics or {}), notes=tuple(notes),
                            criterion=self.criterion, prediction=prediction)

    def tune(self, data: Experiment, controller: LinearController, solver: Solver,
             theta0: np.ndarray | None = None, progress: Progress | None = None) -> TuningResult:
        """Problem → ``solver`` → tuned controller, timed (after :meth:`Solver.prepare`); θ0 = 0 when the
        experiment had no initial controller."""
        solver.prepare()
        t0 = time.perf_counter()
        x0 = np.zeros(controller.n_params) if theta0 is None else np.asarray(theta0, dtype=float)
        problem = self.problem(data, controller, x0)
        result = self.result(problem, solver.solve(problem, progress))
        if not np.all(np.isfinite(result.theta)):
            raise DataError("method", f"{self.name} returned non-finite parameters {result.params}")
        return replace(result, tune_time_s=time.perf_counter() - t0)


class Tuner(Protocol):
    """A per-sample controller that adapts its gains: ``step(r(k), y(k)) -> u(k)``."""

    history: list[list[float]]

    def step(self, r: float, y: float) -> float: ...

    def kernel_spec(self) -> dict[str, Any] | None:
        """Its filters and settings for a compiled online loop, before its first step (None: none)."""
        ...


@dataclass(frozen=True, eq=False)
class OnlineRun:
    """One online run as the pipeline's loop produced it.

    Attributes
    ----------
    data : Experiment
        t, r, u, y of the run.
    tuner : Tuner
        The tuner after the run (its gain history).
    companions : dict
        Output y of each companion loop (:meth:`OnlineMethod.companions`), by label.
    elapsed_s : float
        Wall time of the online run.
    """

    data: Experiment
    tuner: Tuner
    companions: Mapping[str, np.ndarray]
    elapsed_s: float


class OnlineMethod(Method, ABC):
    """A method that tunes inside the loop, sample by sample."""

    @abstractmethod
    def tuner(self, controller: LinearController, theta0: np.ndarray, frozen: bool = False) -> Tuner:
        """The per-sample controller starting from ``theta0`` (``frozen``: gains held)."""

    def companions(self, controller: LinearController, theta0: np.ndarray) -> dict[str, Tuner]:
        """Loops to run beside the online one on the same reference and noise (e.g. frozen gains)."""
        return {}

    @abstractmethod
    def result(self, run: OnlineRun, controller: LinearController) -> TuningResult:
        """The tuning result of an online run."""

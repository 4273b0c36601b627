"""The tune stage, for both kinds of method.

Offline: the method builds a problem from the prefiltered data, the solver solves it, the method
turns the solution into the tuned controller. Online: acquire and tune are one simulation, the
method's tuner being the controller the loop steps (measure y(k), compute u(k), apply u(k)); it
adapts its gains from r(k), y(k) and its own u(k) only. Companion loops the method asks for (the
same loop with frozen gains) run on the same reference and noise.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from methods.base import OfflineMethod, OnlineMethod, OnlineRun, Progress
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.results import TuningResult
from methods.core.seeds import Streams
from methods.optim.base import Solver
from pipeline.data.sources import Signal
from pipeline.stages.loop import simulate
from plants.base import Plant


def tune_offline(method: OfflineMethod, solver: Solver, data: Experiment, controller: LinearController,
                 theta0: np.ndarray | None, progress: Progress | None = None,
                 theta0_key: str = "acquire.initial_params") -> TuningResult:
    """Problem → solution → tuned controller (:meth:`OfflineMethod.tune`); an error about the start
    point names where θ0 came from (``theta0_key``: the controller group's defaults when
    ``acquire.initial_params`` is unset)."""
    try:
        return method.tune(data, controller, solver, theta0, progress)
    except ConfigError as err:
        if err.key == "acquire.initial_params" and theta0_key != err.key:
            raise ConfigError(theta0_key, f"{err.message} (acquire.initial_params is unset)") from None
        raise
    except np.linalg.LinAlgError as err:  # (an SVD that does not converge: inf or 1e300-scale regressors)
        raise DataError("method", f"{method.name}'s least-squares problem cannot be solved ({err}): the filtered data "
                                  "overflow or are degenerate; check the data's scale and excitation") from None


def tune_online(method: OnlineMethod, plant: Plant, source: Signal, controller: LinearController, theta0: np.ndarray,
                streams: Streams) -> tuple[Experiment, TuningResult]:
    """Simulate the loop with the online tuner; return the experiment and the tuning result."""
    ts = plant.sample_time
    t, r = source.sampled(ts)
    tuner = method.tuner(controller, theta0)
    seed = streams.acquisition(0)
    u, y, elapsed = simulate(plant, tuner, r, seed)
    companions = {label: simulate(plant, other, r, seed)[1]
                  for label, other in method.companions(controller, theta0).items()}
    exp = Experiment(ts=ts, t=t, r=r, u=u, y=y, meta={"plant": plant.name, "loop": "closed", "source": "data",
                                                      "signal": source.name, "recorded": False, "online": True,
                                                      "is_step": False})
    result = method.result(OnlineRun(exp, tuner, companions, elapsed), controller)
    return exp, replace(result, tune_time_s=elapsed)

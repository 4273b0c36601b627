"""Online tuning: the initial experiment and the tuning are one closed-loop simulation.

The loop is the same as everywhere (measure y(k), compute u(k), apply u(k)); the controller is the
method's per-sample tuner, which adapts its gains from r(k), y(k) and its own u(k) only.
"""

from __future__ import annotations

import time

import numpy as np

from methods.base import TuningResult
from methods.controllers import LinearController
from pipeline.experiment import Experiment
from plants.base import Plant


def period_sse(t: np.ndarray, y: np.ndarray, y_target: np.ndarray, period_s: float) -> np.ndarray:
    """Σ (y − y_target)² over consecutive periods of ``period_s`` (the last one may be partial)."""
    idx = np.floor(t / period_s + 1e-9).astype(int)
    return np.bincount(idx, weights=(y - y_target) ** 2)


def simulate(plant: Plant, tuner, r: np.ndarray, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
    """The loop of ``plant`` and a per-sample controller ``tuner.step(r, y) -> u``."""
    plant.reset(seed)
    n = r.size
    u = np.empty(n)
    y = np.empty(n)
    step, output, apply = tuner.step, plant.output, plant.apply
    for k in range(n):
        yk = output()
        y[k] = yk
        u[k] = apply(step(float(r[k]), yk))
    return u, y


def run_frozen(plant: Plant, source, controller: LinearController, theta: np.ndarray, method,
               seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same loop with the gains frozen at ``theta``: (r, u, y)."""
    _, r = source.generate(plant.sample_time)
    u, y = simulate(plant, method.tuner(controller, theta, frozen=True), r, seed)
    return r, u, y


def run_online(plant: Plant, source, controller: LinearController, theta0: np.ndarray, method,
               seed: int | None = None) -> tuple[Experiment, TuningResult]:
    """Simulate the loop with the online tuner; return the experiment and the tuning result."""
    ts = plant.sample_time
    t, r = source.generate(ts)
    tuner = method.tuner(controller, theta0)
    n = r.size
    t0 = time.perf_counter()
    u, y = simulate(plant, tuner, r, seed)
    elapsed = time.perf_counter() - t0
    gains = np.array(tuner.history)
    m = method.reference_tf(ts)
    sse = period_sse(t, y, m.filter(r), method.period_s)
    exp = Experiment(ts=ts, t=t, r=r, u=u, y=y, meta={"plant": plant.name, "loop": "closed", "source": "data",
                                                      "signal": source.name, "recorded": False, "online": True,
                                                      "is_step": False})
    theta = gains[-1]
    metrics = {"online_time_s": elapsed, "realtime_factor": (n * ts) / elapsed,
               "sse_first_period": float(sse[0]), "sse_last_period": float(sse[-1]),
               "J_online": float(np.sum(sse))}
    extras = {"gains": gains, "sse_periods": sse,
              "step_metrics": {"sse_period": sse.tolist(),
                               **{name: gains[::100, i].tolist() for i, name in enumerate(controller.names)}}}
    if tuner.compensator_a:
        from methods.deadzone import DeadZoneCompensator

        extras["compensator"] = DeadZoneCompensator(tuner.compensator_a)
    if getattr(method, "compare_frozen", False):
        _, _, y_frozen = run_frozen(plant, source, controller, theta0, method, seed)
        sse_frozen = period_sse(t, y_frozen, m.filter(r), method.period_s)
        extras["sse_frozen"] = sse_frozen
        extras["step_metrics"]["sse_period_frozen"] = sse_frozen.tolist()
        metrics["sse_frozen_last_period"] = float(sse_frozen[-1])
        metrics["sse_frozen_first_period"] = float(sse_frozen[0])
    result = TuningResult(method=method.name, controller=controller, theta=theta, names=controller.names,
                          cost=float(np.sum(sse)), history=sse, n_evals=n, tune_time_s=elapsed,
                          metrics=metrics, extras=extras)
    return exp, result

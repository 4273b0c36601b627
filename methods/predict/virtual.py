"""The prediction of a tuned 1-DOF loop from step data: V-Tiger's virtual response (eqs 7–9), with
a band.

The band comes from the data's own noise. With repeated runs each run gives a prediction and the
prediction from their average is off by their spread over √R; with one run, replicas of the data
with as much noise again (estimated on the steady end) give the spread, which overstates the
data's by √2.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.predict.common import bands_from, low_frequency_sign, margins_of, widen, widened, window_cost
from methods.vtiger.virtual_model import StepOptions, VirtualModel

#: Runs (or noise replicas) a band is estimated from.
SAMPLES = 8
#: A frequency whose estimate of G is less accurate than this (relative) counts as unknown.
MAX_RELATIVE_ERROR = 0.1


def virtual_prediction(step: StepOptions, data: Experiment, result: TuningResult, seed: Any = None,
                       theta0: np.ndarray | None = None, target: np.ndarray | None = None) -> Prediction | None:
    """The virtual response of ``result``'s controller from step data, read with ``step``'s options
    (``steady_window_s``, ``max_frf_error``, ``hold``); raises where the data is no step data.

    ``target`` (M r on the data's scale) adds the predicted J over the step's stretch of the
    record, and with the initial controller ``theta0`` of closed-loop data J0's prediction there."""
    averaged = data.with_(u=data.average()[0], y=data.average()[1], u_runs=None, y_runs=None)
    sigma = noise_level(averaged.y)
    point = _predict(step, averaged, result, sigma, target,
                     theta0 if data.meta.get("loop") == "closed" else None)
    with _quiet():  # (the data's warnings were said once, for the point itself)
        samples, factor, how = _replicas(step, data, averaged, result, sigma, target, theta0, seed)
    bands = widen(bands_from(samples, point.figures), point.figures, factor) if samples else \
        {k: (v, v) for k, v in point.figures.items()}
    bands = widened(bands, point.bands)  # (the interpolation's own uncertainty of the margins)
    bands.pop("J0", None)
    notes = (f"band: {how}",) if how else ("band: the data is noise-free, the prediction exact",)
    if "J" in point.figures and point.y is not None:
        notes += ("J predicted over the step's stretch of the record from "
                  f"{point.start * data.ts:g} s, J0 likewise",)
    return replace(point, bands=bands, notes=point.notes + notes)


def _replicas(step: StepOptions, data: Experiment, averaged: Experiment, result: TuningResult, sigma: float,
              target: np.ndarray | None, theta0: np.ndarray | None, seed: Any
              ) -> tuple[list[dict[str, float]], float, str]:
    """The figures of the data's single runs (or of replicas with its noise again), the factor that
    scales their spread to the band of the average, and how the band was made."""
    samples: list[dict[str, float]] = []
    factor, how = 1.0, ""
    if data.u_runs is not None and data.y_runs is not None and data.u_runs.shape[0] > 1:
        runs = data.u_runs.shape[0]
        for i in np.linspace(0, runs - 1, min(SAMPLES, runs)).astype(int):
            one = data.with_(u=data.u_runs[i], y=data.y_runs[i], u_runs=None, y_runs=None)
            samples.append(_figures(step, one, result, sigma * np.sqrt(runs), target))
        factor, how = 1 / np.sqrt(runs), f"the spread of the predictions from {len(samples)} single runs over √{runs}"
    elif sigma > 0:
        rng = np.random.default_rng(seed)
        c0 = result.controller.tf(theta0) if theta0 is not None and data.meta.get("loop") == "closed" else None
        for _ in range(SAMPLES):
            n = sigma * rng.standard_normal(data.n)
            u = averaged.u - (c0.filter(n) if c0 is not None else 0.0)
            samples.append(_figures(step, averaged.with_(y=averaged.y + n, u=u), result, sigma * np.sqrt(2), target))
        factor, how = 1 / np.sqrt(2), f"{SAMPLES} replicas of the data with its noise ({sigma:.3g}) again, over √2"
    return samples, factor, how


@contextlib.contextmanager
def _quiet():
    """The V-Tiger model's warnings held back (one ``setLevel`` each way: it clears every logger's cache)."""
    quiet = logging.getLogger("methods.vtiger.virtual_model")
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        yield
    finally:
        quiet.setLevel(level)


def _predict(step: StepOptions, data: Experiment, result: TuningResult, sigma: float = 0.0,
             target: np.ndarray | None = None, theta0: np.ndarray | None = None, spread: bool = True) -> Prediction:
    """The virtual response; its margins read where the data knows G (as the periodic predictor
    does); J (and J0 of ``theta0``) against ``target`` over the step's stretch of the record
    (``spread=False``: without the margins' interpolation uncertainty, which a replica's figures do
    not need)."""
    model = step.prepare(data, result.controller, warn=False, optimiser=False)  # (no swarm to evaluate)
    ev = model.evaluate(result.controller_theta, want_u=True, precise=True)
    pred = response_prediction(model, ev)
    costs = {}
    seg = model.step.u00.size - model.step.pad  # (the step's stretch: beyond it the record's r moves on)
    j = window_cost(None if pred.y is None else pred.y[:seg], target, pred.start)
    if j is not None:
        costs["J"] = j
        if theta0 is not None:
            y0 = response_prediction(model, model.evaluate(np.asarray(theta0, dtype=float), want_u=True,
                                                           precise=True)).y
            j0 = window_cost(None if y0 is None else y0[:seg], target, pred.start)
            if j0 is not None:
                costs["J0"] = j0
    vl = model.precise
    w = 2 * np.pi * vl.sel / (vl.n * data.ts)
    k = result.controller.tf(result.controller_theta)
    with np.errstate(all="ignore"):
        g = (vl.Y0s / vl.U0s).astype(complex)
        rel = np.sqrt(vl.n) * sigma / np.abs(vl.Y0s)
    known = (np.abs(vl.U0s) > 1e-9 * np.abs(vl.U0s).max()) & (w > 0) & np.isfinite(g) & (rel <= MAX_RELATIVE_ERROR)
    margins, unknown, spread_of = margins_of(g, w, known, k, spread)
    figures = {key: v for key, v in pred.figures.items() if key not in ("gain_margin_db", "phase_margin_deg")}
    figures.update(margins)
    figures["low_frequency_sign"] = low_frequency_sign(g[known], w[known], k)
    figures.update(costs)
    window = (pred.start, pred.start + min(seg, data.n - pred.start)) if costs else None
    said = tuple(f"the step data: {w}" for w in model.step.warnings)  # (A6: the virtual response assumes it)
    return replace(pred, figures=figures, unknown=tuple(unknown), bands=spread_of, cost_window=window,
                   notes=pred.notes + said)


def _figures(step: StepOptions, data: Experiment, result: TuningResult, sigma: float,
             target: np.ndarray | None = None) -> dict[str, float]:
    try:
        return dict(_predict(step, data, result, sigma, target, spread=False).figures)  # (a replica's figures only)
    except Exception:  # noqa: BLE001 - a replica that fails counts as none
        return {}


def response_prediction(model: VirtualModel, ev: Mapping[str, np.ndarray]) -> Prediction:
    """The virtual response of a precise evaluation (:meth:`VirtualModel.evaluate`) as a Prediction."""
    step = model.step
    size = float(step.r00[-1]) or 1.0
    figures = {k: float(ev[k][0]) for k in ("overshoot_pct", "settling_time_s", "rise_time_s", "gain_margin_db",
                                           "phase_margin_deg")}
    if ev.get("u") is not None:
        figures["u_peak"] = float(np.max(np.abs(ev["u"][0, step.start:])) / abs(size))
    return Prediction(figures={k: v for k, v in figures.items() if np.isfinite(v)},
                      y=ev["y"][0, step.pad:] + step.rest[1], u=ev["u"][0, step.pad:] + step.rest[0],
                      source="the virtual closed-loop response computed from the step data (V-Tiger, eqs 7-9)",
                      start=step.offset, step_y=ev["y"][0, step.start:] / size,
                      step_u=None if ev.get("u") is None else ev["u"][0, step.start:] / size)


def noise_level(y: np.ndarray) -> float:
    """The white noise on a signal, from the steady last fifth: std(Δy)/√2."""
    tail = np.asarray(y, dtype=float)[-max(16, y.size // 5):]
    sigma = float(np.std(np.diff(tail)) / np.sqrt(2))
    span = float(np.ptp(y)) or 1.0
    return sigma if sigma > 1e-9 * span else 0.0

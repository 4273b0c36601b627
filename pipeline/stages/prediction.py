"""The prediction inside validate: the tuned loop predicted from the experiment's data alone, its
metrics, and, wherever a simulator exists, its comparison with the truth.

Metric names: ``predicted_<figure>`` and ``predicted_<figure>_band`` (the half-width of the band,
as in "31 % ± 6 %") for the figures of :data:`methods.predict.common.FIGURES`;
``prediction_error_<figure>`` = predicted − true and ``prediction_covered`` (1 when the truth of
every compared figure lies inside its band, else 0) where a simulator gives the truth: the tuned
loop's response to a unit step from rest, over the horizon the prediction covers (the linear
model's exact response and margins for a linear plant, a noise-free simulated step run else).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from methods.base import Method
from methods.core.analysis import loop_margins
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.predict.common import FIGURES, model_figures, step_figures_of
from pipeline.stages.loop import run_loop
from plants.base import Plant

#: The figures compared with the truth, and the error a user would still call right.
TOLERANCES = {"overshoot_pct": 3.0, "settling_time_s": 0.10, "gain_margin_db": 1.0, "phase_margin_deg": 5.0}


@dataclass(frozen=True, eq=False)
class PredictionCheck:
    """A prediction, its metrics and notes, and the truth it was compared with (if any)."""

    prediction: Prediction | None
    metrics: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    truth: dict[str, float] = field(default_factory=dict)
    true_y: np.ndarray | None = None
    seconds: float = 0.0


def predict(method: Method, data: Experiment, result: TuningResult, predictor: str = "auto", seed: Any = None,
            theta0: np.ndarray | None = None) -> tuple[Prediction | None, float]:
    """The method's data-based prediction of its tuned loop, and the time it took."""
    t0 = time.perf_counter()
    pred = method.predict(data, result, predictor=predictor, seed=seed, theta0=theta0)
    return pred, time.perf_counter() - t0


def prediction_metrics(pred: Prediction) -> dict[str, float]:
    """``predicted_*`` and ``predicted_*_band`` of a prediction."""
    out = {}
    for k in FIGURES:
        if k in pred.figures:
            out[f"predicted_{k}"] = float(pred.figures[k])
            if k in pred.bands:
                lo, hi = pred.bands[k]
                out[f"predicted_{k}_band"] = float((hi - lo) / 2)
    if pred.stable is not None:
        out["predicted_stable"] = float(pred.stable)
    return out


def prediction_notes(pred: Prediction) -> list[str]:
    """One line saying what was predicted, with its bands, and the predictor's own notes."""
    shown = []
    for k, label, unit in (("overshoot_pct", "overshoot", "%"), ("settling_time_s", "settling", "s"),
                           ("gain_margin_db", "GM", "dB"), ("phase_margin_deg", "PM", "deg")):
        if k in pred.figures:
            v = pred.figures[k]
            lo, hi = pred.bands.get(k, (v, v))
            shown.append(f"{label} {v:.3g} {unit} ± {max(hi - v, v - lo):.2g}")
        elif k in pred.unknown:
            shown.append(f"{label} unknown" + (" (longer than the data covers)" if k == "settling_time_s" else
                                               "" if k == "overshoot_pct" else
                                               " (its crossover lies where the data has no excitation)"))
    head = "predicted unstable" if pred.stable is False else "predicted " + ", ".join(shown)
    return [f"{head} — {pred.source}", *pred.notes]


#: The truth's step response runs this many times the prediction's horizon (to its settling).
TRUTH_SPAN = 5


def true_figures(plant: Plant, result: TuningResult, n: int, size: float, seed: Any) -> tuple[dict[str, float],
                                                                                              np.ndarray | None]:
    """The tuned loop's unit-step figures (its response over ``TRUTH_SPAN`` × ``n`` samples) and its
    margins, from the simulator; and the response over the first ``n`` samples."""
    g = plant.linear_model()
    if g is not None and plant.is_linear and result.loop.compensator is None and result.loop.reference is None:
        figs, y, _ = model_figures(g, result.loop.feedback, TRUTH_SPAN * n)
        return figs, y[:n]
    r = np.concatenate([np.zeros(max(1, n // 10)), np.full(TRUTH_SPAN * n, size)])
    loop = run_loop(plant, result.loop, r, seed)
    y = (loop.y if loop.y_true is None else loop.y_true)
    k = r.size - TRUTH_SPAN * n
    ys = (y[k:] - np.mean(y[: k])) / size
    us = (loop.u[k:] - np.mean(loop.u[:k])) / size
    return step_figures_of(np.arange(ys.size) * plant.sample_time, ys, us, 1.0), ys[:n]


def compare(pred: Prediction, truth: dict[str, float]) -> tuple[dict[str, float], list[str]]:
    """``prediction_error_*`` and ``prediction_covered`` of a prediction against the truth."""
    out: dict[str, float] = {}
    if truth.get("closed_loop_stable") == 0.0:
        agrees = pred.stable is False
        out["prediction_covered"] = float(agrees)
        return out, [] if agrees else ["the tuned loop is unstable, and the prediction did not say so"]
    if pred.stable is False:
        out["prediction_covered"] = 0.0
        return out, ["the prediction says unstable, but the tuned loop is stable"]
    covered = []
    for k in TOLERANCES:
        p, t = pred.figures.get(k), truth.get(k)
        if p is None and t is None:
            continue
        if p is None:
            continue  # declined ("unknown": the data cannot tell) or not a figure of this predictor
        if t is None:  # the prediction gives a figure (a settling, a crossover) that the true loop has not
            covered.append(False)
            out[f"prediction_covered_{k}"] = 0.0
            continue
        out[f"prediction_error_{k}"] = float(p - t)
        lo, hi = pred.bands.get(k, (p, p))
        covered.append(bool(lo <= t <= hi))
        out[f"prediction_covered_{k}"] = float(covered[-1])
    notes = []
    if covered:
        out["prediction_covered"] = float(all(covered))
        if not all(covered):
            notes.append("the simulator's truth lies outside the prediction's band for: " + ", ".join(
                k for k in TOLERANCES if out.get(f"prediction_covered_{k}") == 0.0))
    return out, notes


def check(method: Method, data: Experiment, result: TuningResult, plant: Plant | None, predictor: str = "auto",
          seed: Any = None, theta0: np.ndarray | None = None, truth_seed: Any = None,
          margins: dict[str, float] | None = None) -> PredictionCheck:
    """Predict, and where ``plant`` simulates the truth, compare (see the module doc). ``margins``:
    the true loop's :func:`~methods.core.analysis.loop_margins`, if validate has them already."""
    pred, seconds = predict(method, data, result, predictor, seed, theta0)
    if pred is None or not (pred.figures or pred.unknown or pred.stable is False):
        return PredictionCheck(None, {"predict_time_s": seconds}, [] if pred is None else list(pred.notes),
                               seconds=seconds)
    metrics = {**prediction_metrics(pred), "predict_time_s": seconds}
    notes = prediction_notes(pred)
    truth: dict[str, float] = {}
    true_y = None
    if plant is not None:
        caveat = plant.prediction_caveat
        if caveat:
            notes.append(caveat)
        n = pred.step_y.size if pred.step_y is not None else data.n
        size = float(np.ptp(data.r)) / (2 if np.min(data.r) < 0 < np.max(data.r) else 1) or 1.0
        truth, true_y = true_figures(plant, result, n, size, truth_seed)
        g = plant.linear_model()
        if g is not None and result.loop.compensator is None:
            margins = margins if margins is not None else loop_margins(g, result.loop.feedback)
            truth.update({k: v for k, v in margins.items() if k in FIGURES or k == "closed_loop_stable"})
        cmp, more = compare(pred, truth)
        metrics.update(cmp)
        notes.extend(more)
    return PredictionCheck(pred, metrics, notes, truth, true_y, seconds)

"""The prediction inside validate: the tuned loop predicted from the experiment's data alone, its
metrics, and, wherever a simulator exists, its comparison with the truth.

Metric names: ``predicted_<figure>`` with its band ``predicted_<figure>_lo`` and
``predicted_<figure>_hi`` for the figures of :data:`methods.predict.common.FIGURES` (``predicted_J``
and ``predicted_J0``: J of the tuned and of the initial loop over the same stretch of the record);
``prediction_error_<figure>`` = predicted − true, ``prediction_covered_<figure>`` (1 when the truth
lies in [lo, hi]) and ``prediction_covered`` (every compared figure covered) where a simulator gives
the truth: the tuned loop's response to a unit step from rest, over the horizon the prediction
covers (the linear model's exact response and margins for a linear plant, a noise-free simulated
step run else), and its J on the record's reference over the prediction's window. The console,
``summary.json``, MLflow and the plots show the same [lo, hi].
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from methods.base import Method
from methods.core.analysis import loop_margins
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.core.transfer import DiscreteTF
from methods.predict.common import (
    FIGURES,
    closed_loop_output,
    model_figures,
    starts_warm,
    step_figures_of,
    tolerance,
    window_cost,
)
from pipeline.stages.loop import run_loop
from plants.base import Plant

#: The figures compared with the truth (their tolerances: :data:`methods.predict.common.TOLERANCES`).
COMPARED = ("overshoot_pct", "settling_time_s", "gain_margin_db", "phase_margin_deg", "J")
#: J is judged on the criterion's scale too: a miss of 1 % of J0 (without J0, 0.1 % of the energy
#: of M r about its mean) does not change what J says.
J_SCALE = 0.01
#: How each figure is shown: (label, unit).
LABELS = {"overshoot_pct": ("overshoot", "%"), "settling_time_s": ("settling", "s"), "gain_margin_db": ("GM", "dB"),
          "phase_margin_deg": ("PM", "deg"), "J": ("J", "")}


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
            theta0: np.ndarray | None = None, target: np.ndarray | None = None) -> tuple[Prediction | None, float]:
    """The method's data-based prediction of its tuned loop, and the time it took."""
    t0 = time.perf_counter()
    pred = method.predict(data, result, predictor=predictor, seed=seed, theta0=theta0, target=target)
    return pred, time.perf_counter() - t0


def prediction_metrics(pred: Prediction) -> dict[str, float]:
    """``predicted_*``, ``predicted_*_lo`` and ``predicted_*_hi`` of a prediction."""
    out = {}
    for k in FIGURES:
        if k in pred.figures:
            out[f"predicted_{k}"] = float(pred.figures[k])
            if k in pred.bands:
                lo, hi = pred.bands[k]
                out[f"predicted_{k}_lo"], out[f"predicted_{k}_hi"] = float(lo), float(hi)
    if pred.stable is not None:
        out["predicted_stable"] = float(pred.stable)
    return out


def band_text(value: float, lo: float | None, hi: float | None, unit: str = "") -> str:
    """"31 % [25, 38]": a figure and its band, the same wherever it is shown."""
    unit = f" {unit}" if unit else ""
    if lo is None or hi is None or (lo == value == hi):
        return f"{value:.3g}{unit}"
    return f"{value:.3g}{unit} [{lo:.3g}, {hi:.3g}]"


def described(metrics: Mapping[str, float], unknown: tuple[str, ...] = ()) -> str:
    """"predicted overshoot 31 % [25, 38], settling 2.1 s [1.9, 2.4], ..." from ``predicted_*``
    metrics (and the figures the data cannot tell)."""
    if metrics.get("predicted_stable") == 0.0:
        return "predicted unstable (no step figures or margins)"
    shown = []
    for k, (label, unit) in LABELS.items():
        if f"predicted_{k}" in metrics:
            shown.append(f"{label} " + band_text(metrics[f"predicted_{k}"], metrics.get(f"predicted_{k}_lo"),
                                                 metrics.get(f"predicted_{k}_hi"), unit))
            if k == "J" and "predicted_J0" in metrics:
                shown[-1] += f" (J0 {metrics['predicted_J0']:.3g})"
        elif k in unknown:
            shown.append(f"{label} unknown" + (" (longer than the data covers)" if k == "settling_time_s" else
                                               " (its crossover lies where the data has no excitation)"
                                               if k in ("gain_margin_db", "phase_margin_deg") else ""))
    return "predicted " + ", ".join(shown) if shown else ""


def prediction_notes(pred: Prediction) -> list[str]:
    """One line saying what was predicted, with its bands, and the predictor's own notes."""
    return [f"{described(prediction_metrics(pred), pred.unknown) or 'predicted nothing'} — {pred.source}",
            *pred.notes]


#: The truth's step response runs this many times the prediction's horizon (to its settling).
TRUTH_SPAN = 5
#: A nonlinear plant's truth is the mean of at most this many simulated step runs (as many as the
#: validation repeats).
TRUTH_RUNS = 8


def true_figures(plant: Plant, result: TuningResult, n: int, size: float, seed: Any, level: float = 0.0,
                 runs: int = 1) -> tuple[dict[str, float], np.ndarray | None]:
    """The tuned loop's unit-step figures (its response over ``TRUTH_SPAN`` × ``n`` samples) and its
    margins, from the simulator; and the response over the first ``n`` samples.

    A nonlinear plant's step is of the record's ``size`` from the record's own operating point
    ``level`` (reached after a warm-up), as its data was: a motor with friction stepped from rest
    is another loop. ``runs`` noise-free runs are averaged (as the validation averages its repeats)."""
    g = plant.linear_model()
    if g is not None and plant.is_linear and result.loop.compensator is None and result.loop.reference is None:
        figs, y, _ = model_figures(g, result.loop.feedback, TRUTH_SPAN * n)
        return figs, y[:n]
    r = level + np.concatenate([np.zeros(max(1, n // 10)), np.full(TRUTH_SPAN * n, size)])
    if runs == 1 or seed is None:
        seeds = [seed] * runs
    else:
        seeds = (seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)).spawn(runs)
    loops = [run_loop(plant, result.loop, r, s, n if level else 0) for s in seeds]  # (a warm-up at the level)
    # (the mean of noise-free runs: what noise the loop itself carries, a quantised sensor's
    # limit cycle, a load's ripple, averages out as it does in the validation's repeats)
    y = np.mean([d.y if d.y_true is None else d.y_true for d in loops], axis=0)
    u = np.mean([d.u for d in loops], axis=0)
    k = r.size - TRUTH_SPAN * n
    ys = (y[k:] - np.mean(y[: k])) / size
    us = (u[k:] - np.mean(u[:k])) / size
    return step_figures_of(np.arange(ys.size) * plant.sample_time, ys, us, 1.0), ys[:n]


def compare(pred: Prediction, truth: dict[str, float], j_scale: float = 0.0) -> tuple[dict[str, float], list[str]]:
    """``prediction_error_*``, ``prediction_covered_*`` and ``prediction_covered`` of a prediction
    against the truth; a note names every figure that misses, and (``prediction_missed``) those
    outside the band by more than the tolerance a user would still call right (for J at least
    ``j_scale``: a miss that small does not change what J says)."""
    out: dict[str, float] = {}
    if truth.get("closed_loop_stable") == 0.0:
        agrees = pred.stable is False
        out["prediction_covered"] = float(agrees)
        if agrees:
            return out, []
        out["prediction_missed"] = 1.0
        return out, ["the prediction misses the validated loop: the tuned loop is unstable, and the prediction "
                     "did not say so"]
    if pred.stable is False:
        out["prediction_covered"], out["prediction_missed"] = 0.0, 1.0
        return out, ["the prediction misses the validated loop: it says unstable, but the tuned loop is stable"]
    covered, missed = [], []
    for k in COMPARED:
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
        tol = tolerance(k, t) if k != "J" else max(tolerance(k, t), j_scale)
        if max(lo - t, t - hi) > tol:
            missed.append(f"{LABELS[k][0]} predicted {band_text(p, lo, hi)}, true {t:.3g}")
    notes = []
    if covered:
        out["prediction_covered"] = float(all(covered))
        if not all(covered):
            notes.append("the simulator's truth lies outside the prediction's band for: " + ", ".join(
                k for k in COMPARED if out.get(f"prediction_covered_{k}") == 0.0))
    if missed:
        out["prediction_missed"] = float(len(missed))
        notes.append("the prediction misses the validated loop beyond the tolerances: " + "; ".join(missed))
    return out, notes


def record_target(raw: Experiment, data: Experiment, m: DiscreteTF | None) -> np.ndarray | None:
    """M r over the record on the scale of the data the method saw (its operating point removed):
    what the predicted J is measured against."""
    if m is None:
        return None
    op = float(((data.meta or {}).get("operating_point") or {}).get("y", 0.0))
    return m.filter(np.asarray(raw.r, dtype=float)) - op


def true_cost(plant: Plant, result: TuningResult, raw: Experiment, m: DiscreteTF, window: tuple[int, int],
              seed: Any) -> float | None:
    """The tuned loop's J on the record's reference over ``window``, without measurement noise,
    from the same start as the record (at rest, or at its level for r(0))."""
    r = np.asarray(raw.r, dtype=float)
    warm = starts_warm(r, raw.y)
    g = plant.linear_model()
    if g is not None and plant.is_linear and result.loop.compensator is None and result.loop.reference is None:
        y = closed_loop_output(g, result.loop.feedback, r, warm)
    else:
        loop = run_loop(plant, result.loop, r, seed, r.size if warm else 0)
        y = loop.y if loop.y_true is None else loop.y_true
    a, b = window
    return window_cost(y[a:b], m.filter(r), a)


def check(method: Method, data: Experiment, result: TuningResult, plant: Plant | None, predictor: str = "auto",
          seed: Any = None, theta0: np.ndarray | None = None, truth_seed: Any = None,
          margins: dict[str, float] | None = None, raw: Experiment | None = None,
          m: DiscreteTF | None = None, truth_runs: int = 1) -> PredictionCheck:
    """Predict, and where ``plant`` simulates the truth, compare (see the module doc). ``margins``:
    the true loop's :func:`~methods.core.analysis.loop_margins`, if validate has them already;
    ``raw`` and ``m``: the record as acquired and the reference model, for the predicted J;
    ``truth_runs``: the validation's repeats (a nonlinear plant's truth averages as many runs, at
    most ``TRUTH_RUNS``)."""
    raw = data if raw is None else raw
    target = record_target(raw, data, m)
    pred, seconds = predict(method, data, result, predictor, seed, theta0, target)
    if pred is None or not (pred.figures or pred.unknown or pred.stable is False):
        return PredictionCheck(None, {"predict_time_s": seconds}, [] if pred is None else list(pred.notes),
                               seconds=seconds)
    metrics = {**prediction_metrics(pred), "predict_time_s": seconds}
    notes = prediction_notes(pred)
    truth: dict[str, float] = {}
    true_y = None
    if plant is not None and not plant.simulated:
        notes.append(f"the prediction is not checked against plant {plant.name}: it is a live device, and the "
                     "check would take more experiments on it (the validation run is the loop's own record)")
    elif plant is not None:
        caveat = plant.prediction_caveat
        if caveat:
            notes.append(caveat)
        n = pred.step_y.size if pred.step_y is not None else data.n
        size = float(np.ptp(data.r)) / (2 if np.min(data.r) < 0 < np.max(data.r) else 1) or 1.0
        truth, true_y = true_figures(plant, result, n, size, truth_seed, float(np.asarray(raw.r)[0]),
                                     runs=max(1, min(truth_runs, TRUTH_RUNS)))
        g = plant.linear_model()
        if g is not None and result.loop.compensator is None:
            margins = margins if margins is not None else loop_margins(g, result.loop.feedback)
            truth.update({k: v for k, v in margins.items() if k in FIGURES or k == "closed_loop_stable"})
        if m is not None and pred.cost_window is not None and "J" in pred.figures \
                and truth.get("closed_loop_stable") != 0.0:
            j = true_cost(plant, result, raw, m, pred.cost_window, truth_seed)
            if j is not None:
                truth["J"] = j
        energy = 0.0 if target is None else float(np.sum((target - np.mean(target)) ** 2))
        cmp, more = compare(pred, truth, J_SCALE * pred.figures.get("J0", 0.1 * energy))
        metrics.update(cmp)
        notes.extend(more)
    return PredictionCheck(pred, metrics, notes, truth, true_y, seconds)

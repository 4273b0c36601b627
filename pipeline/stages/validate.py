"""The validate stage: the closed loop with the tuned controller, and its figures.

Metric names: ``J`` = Σ(y − M r)² of the validation run, ``J0`` the same for the initial
closed-loop experiment, ``overshoot_pct``, ``settling_time_s`` (2 %), ``rise_time_s`` (10–90 %)
from python-control's ``step_info`` when the reference is a step, ``gain_margin_db`` and
``phase_margin_deg`` of the loop G·C and ``closed_loop_stable`` from the closed-loop poles (roots of
the characteristic polynomial, never a sum of transfer-function objects), and the control effort
``u_rms``, ``u_peak``. Recorded data has no simulator: the figures are the method's data-based
prediction (``predicted_*``). A figure that does not apply is absent, not zero.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from methods.base import Method
from methods.core import checks
from methods.core.analysis import closed_loop_dc_gain, closed_loop_radius, has_integrator, loop_margins
from methods.core.errors import DataError
from methods.core.experiment import Experiment
from methods.core.results import LoopController, TuningResult
from methods.core.seeds import Streams
from methods.core.step import step_index, step_info
from methods.core.transfer import DiscreteTF
from pipeline.stages.loop import LoopData, run_loop
from pipeline.stages.prediction import PredictionCheck, check
from plants.base import Plant

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Validation:
    """Metrics and signals of the validate stage."""

    metrics: dict[str, float]
    loop: LoopData | None
    y_model: np.ndarray | None
    notes: list[str] = field(default_factory=list)
    #: the method's data-based prediction of the validated loop's output (V-Tiger), on the data's scale
    y_virtual: np.ndarray | None = None
    #: the data-based prediction of the tuned loop, with bands, and its comparison with the truth
    check: PredictionCheck | None = None


def tracking_cost(y: np.ndarray, r: np.ndarray, m: DiscreteTF | None) -> tuple[float | None, np.ndarray | None]:
    """J = Σ (y − M r)² and M r (None when there is no reference model)."""
    if m is None:
        return None, None
    yd = m.filter(r)
    e = y - yd
    if not np.all(np.isfinite(e)):
        return None, yd
    return float(e @ e), yd


def steady_gain(g: DiscreteTF | None, loop: LoopController, linear: bool) -> float | None:
    """The loop's steady output per unit step of r, T(1): 1 with integral action (a pole at z = 1 in
    the controller or the plant of a 1-DOF loop, whatever the plant's nonlinearity, if it settles at
    all), else the closed-loop DC gain of a linear plant's model; None where it cannot be known."""
    if loop.reference is None and (has_integrator(loop.feedback) or (g is not None and has_integrator(g))):
        return 1.0
    if g is not None and linear:
        gain = closed_loop_dc_gain(g, loop.feedback, loop.reference)
        return gain if np.isfinite(gain) else None
    return None


#: What a run says when a loop's steady state cannot be known.
UNKNOWN_STEADY = ("step figures of the {what} are read against the end of the record: its steady state is unknown "
                  "(a nonlinear plant and no integral action)")


def judged_step_metrics(t: np.ndarray, y: np.ndarray, y_true: np.ndarray | None, r: np.ndarray, start: float,
                        gain: float | None, prefix: str = "") -> dict[str, float]:
    """Step figures of a loop (:func:`methods.core.step.step_figures`), each relative to the
    operating point before the step and measured against the loop's steady state: the operating
    point plus ``gain`` (the loop's T(1), :func:`steady_gain`) times the step of ``r``; None: the
    end of the record.

    They are taken from the output without measurement noise (``y_true``) when the simulation
    knows it: the overshoot is a peak and the settling time the last exit from a 2 % band, so on a
    noisy measurement they grade the noise, not the loop. The figures of the measured ``y`` are
    then added as ``measured_*``. A figure the horizon cannot hold (a loop that has not settled by
    the end of the run) is absent.
    """
    k0 = int(np.searchsorted(t, start - 1e-12))
    tail = max(3, r.size // 50)
    size = float(np.mean(r[-tail:])) - (float(np.mean(r[:k0])) if k0 > 0 else 0.0)

    def figures(x: np.ndarray) -> dict[str, float]:
        base = float(np.mean(x[:k0])) if k0 > 0 else 0.0
        return step_info(t, x, start, base, final=None if gain is None else gain * size)

    if y_true is None:
        return {f"{prefix}{k}": v for k, v in figures(y).items()}
    out = {f"{prefix}{k}": v for k, v in figures(y_true).items()}
    if np.any(y != y_true):
        out.update({f"{prefix}measured_{k}": v for k, v in figures(y).items()})
    return out


def effort(u: np.ndarray) -> dict[str, float]:
    if not np.all(np.isfinite(u)):
        return {}
    return {"u_rms": float(np.sqrt(np.mean(u ** 2))), "u_peak": float(np.max(np.abs(u)))}


def initial_metrics(exp: Experiment, m: DiscreteTF | None) -> dict[str, float]:
    """J0 (and J0_track = Σ(y0 − r)²) of a closed-loop initial experiment (an online run is not one:
    its method reports the initial controller's J0 from the loop frozen at θ0)."""
    if exp.meta.get("loop") != "closed" or exp.meta.get("online"):
        return {}
    out = {}
    j0, _ = tracking_cost(exp.y, exp.r, m)
    if j0 is not None:
        out["J0"] = j0
    e = exp.y - exp.r
    out["J0_track"] = float(e @ e)
    return out


def operating_point(data: Experiment | None) -> float:
    """The output's operating point that the prefilter removed (0 if none)."""
    return float(((data.meta if data is not None else {}).get("operating_point") or {}).get("y", 0.0))


def initial_step_figures(exp: Experiment, gain: float | None) -> dict[str, float]:
    """The initial controller's own step figures (from the average when the runs were repeated),
    against the initial loop's steady state (``gain``: its T(1), :func:`steady_gain`)."""
    if exp.meta.get("loop") != "closed":
        return {}
    k = step_index(exp.r) if exp.meta.get("recorded") else None
    if not exp.meta.get("is_step") and k is None:
        return {}
    start = exp.meta.get("step_start", 0.0) if k is None else float(exp.t[k])
    return judged_step_metrics(exp.t, exp.average()[1], exp.y_true, exp.r, start, gain, prefix="initial_")


def initial_gain(g: DiscreteTF | None, result: TuningResult, theta0: np.ndarray | None,
                 linear: bool) -> float | None:
    """T(1) of the loop that took the data (the initial controller θ0 in a 1-DOF loop; None: unknown)."""
    if theta0 is None or not np.any(theta0):
        return None
    return steady_gain(g, LoopController(result.controller.tf(theta0)), linear)


def validate_recorded(raw: Experiment, data: Experiment, result: TuningResult, method: Method,
                      m: DiscreteTF | None, predictor: str = "auto", seed=None,
                      theta0: np.ndarray | None = None) -> Validation:
    """Recorded data without a simulator: the data's figures and the method's prediction of the tuned loop."""
    metrics = {**initial_metrics(raw, m), **initial_step_figures(raw, initial_gain(None, result, theta0, False)),
               "tune_time_s": float(result.tune_time_s), **result.metrics}
    notes = [*result.notes, "recorded data without a simulator: no closed-loop validation run"]
    found = check(method, data, result, None, predictor, seed, theta0, raw=raw, m=m)
    metrics.update(found.metrics)
    notes.extend(found.notes)
    if found.prediction is not None:
        notes.append("predicted_* figures are predictions from the data for the tuned controller, not measurements")
    return Validation(metrics=without_meaningless(metrics, notes, raw.r), loop=None, y_model=None, notes=notes,
                      check=found)


#: J0 below this share of the reference's energy Σ r² says the criterion has nothing to judge.
NEGLIGIBLE_J0 = 1e-9


def without_meaningless(metrics: dict[str, float], notes: list[str], r: np.ndarray | None = None) -> dict[str, float]:
    """The figures that mean nothing for this run taken out, with a note: J, J0 and their
    predictions where J0 is negligible (the criterion does not judge a run whose initial loop
    already is the reference model, or whose signals barely move); the margins of a loop that is
    unstable (a margin is a distance from instability, which an unstable loop does not have)."""
    out = dict(metrics)
    j0 = out.get("J0")
    energy = float(np.dot(r, r)) if r is not None else 0.0
    if j0 is not None and j0 <= NEGLIGIBLE_J0 * max(energy, 1.0):
        for k in [k for k in out if k in ("J", "J0") or k.startswith(("predicted_J", "prediction_error_J",
                                                                       "prediction_covered_J"))]:
            out.pop(k)
        notes.append(f"J0 = {j0:.3g} is negligible against the reference's energy: J is not reported (the criterion "
                     "does not judge this run; see the step figures)")
    if out.get("closed_loop_stable") == 0.0:
        for k in ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s", "phase_crossover_rad_s"):
            out.pop(k, None)
    return out


#: A validation output this many times larger than the reference and the data has diverged.
DIVERGENCE = 1e6


def check_bounded(loop: LoopData, raw: Experiment, plant: Plant, result: TuningResult) -> None:
    """Refuse a tuned loop that diverges in the validation run: its figures would be meaningless numbers."""
    scale = max(float(np.max(np.abs(loop.r))), float(np.max(np.abs(raw.y))), 1e-12)
    finite = np.all(np.isfinite(loop.y)) and np.all(np.isfinite(loop.u))
    peak = float(np.max(np.abs(loop.y))) if finite else float("inf")
    if peak <= DIVERGENCE * scale:
        return
    g = plant.linear_model()
    radius = ""
    if g is not None:
        radius = f", closed-loop pole radius {closed_loop_radius(g, result.loop.feedback):.4f}"
    given = result.method == "none"  # (method=none evaluates the user's gains: they are at fault, not a tuner)
    raise DataError("method.params" if given else "method",
                    f"the {'given' if given else 'tuned'} controller makes the loop diverge in the validation run (|y| "
                    f"reached {peak:.3g} against {scale:.3g} in the data{radius})"
                    + (": these gains do not stabilise the plant" if given else ": the result is unusable"))


def validate(plant: Plant, raw: Experiment, data: Experiment, result: TuningResult, m: DiscreteTF | None,
             streams: Streams, reference: np.ndarray | None = None, warmup_s: float = 0.0,
             repeats: int = 1, method: Method | None = None, predictor: str = "auto",
             theta0: np.ndarray | None = None) -> Validation:
    """Run the tuned loop on ``plant`` and compute its metrics.

    Parameters
    ----------
    raw, data : Experiment
        The initial experiment as acquired, and as the method saw it (after the prefilter; its
        operating point maps a prediction back to the data's scale).
    m : DiscreteTF or None
        The reference model of J = Σ(y − M r)².
    streams : Streams
        The noise seed of each validation run (``validation(i)``).
    reference : ndarray, optional
        Reference of the validation run (default: that of the initial experiment).
    warmup_s : float
        The loop runs this long at r(0) before the validation run is recorded (as acquire did).
    repeats : int
        Average this many validation runs with independent noise (time-synchronous, like the data).
    method, predictor, theta0
        The method whose :meth:`~methods.base.Method.predict` predicts the tuned loop from ``data``
        (None: no prediction), the predictor it uses, and the controller that took the data; the
        prediction is compared with the simulator's truth (:mod:`pipeline.stages.prediction`).
    """
    checks.samples(raw.n * repeats, "validate.repeats", f"{repeats} runs of {raw.n:,} samples are "
                                                       f"{raw.n * repeats:,} samples")
    g = plant.linear_model()
    start_gain = initial_gain(g, result, theta0, plant.is_linear)
    metrics = {**initial_metrics(raw, m), **initial_step_figures(raw, start_gain),
               "tune_time_s": float(result.tune_time_s), **result.metrics}
    notes = list(result.notes)
    margins = loop_margins(g, result.loop.feedback) if g is not None else None
    found = None
    if method is not None:  # (predicted from the data before the validation run checks it)
        found = check(method, data, result, plant, predictor, streams.prediction(), theta0, streams.truth(), margins,
                      raw=raw, m=m, truth_runs=repeats)
        metrics.update(found.metrics)
        notes.extend(found.notes)
        if found.prediction is not None:
            log.info("%s", found.notes[0])
    r = raw.r if reference is None else reference
    n_warm = int(round(warmup_s / raw.ts))
    loop = run_loop(plant, result.loop, r, streams.validation(0), n_warm)
    if repeats > 1:
        runs = [loop] + [run_loop(plant, result.loop, r, streams.validation(i), n_warm) for i in range(1, repeats)]
        mean = lambda key: np.mean([getattr(d, key) for d in runs], axis=0)
        loop = LoopData(r=loop.r, u=mean("u"), y=mean("y"), y_true=None if loop.y_true is None else mean("y_true"))
        notes.append(f"validation figures are from the time-synchronous average of {repeats} runs")
    check_bounded(loop, raw, plant, result)
    j, yd = tracking_cost(loop.y, loop.r, m)
    if j is not None:
        metrics["J"] = j
    e = loop.y - loop.r
    metrics["J_track"] = float(e @ e)  # the tuned loop's tracking error, beside the initial J0_track (every method)
    if raw.meta.get("is_step"):
        gain = steady_gain(g, result.loop, plant.is_linear)
        figures = judged_step_metrics(raw.t, loop.y, loop.y_true, loop.r, raw.meta.get("step_start", 0.0), gain)
        metrics.update(figures)
        if gain is None:
            notes.append(UNKNOWN_STEADY.format(what="tuned loop"))
        if "settling_time_s" not in figures:
            notes.append(f"settling time of the tuned loop: longer than the horizon (it is outside the 2 % band "
                         f"of its steady state at the end of the {raw.t[-1] - raw.t[0] + raw.ts:g} s run)")
    metrics.update(effort(loop.u))
    y_virtual = None
    if result.prediction is not None and result.prediction.y is not None and reference is None:
        # the method's prediction of this very loop from the one-shot data (V-Tiger)
        y = loop.y if loop.y_true is None else loop.y_true
        pred, k = result.prediction.y + operating_point(data), result.prediction.start
        n = min(pred.size, y.size - k)
        y_virtual = np.full(y.size, np.nan)
        y_virtual[k:k + n] = pred[:n]
        metrics["virtual_error_max"] = float(np.max(np.abs(y[k:k + n] - y_virtual[k:k + n])))
    if margins is not None:
        metrics.update(margins)
        if metrics.get("closed_loop_stable") == 0.0:
            notes.append("the tuned closed loop is unstable (largest closed-loop pole radius "
                         f"{metrics['closed_loop_pole_radius']:.6f}): it has no margins, and its other figures cover "
                         "the simulated horizon only")
        if not plant.is_linear:
            notes.append("margins and stability are those of the plant's linear part "
                         "(saturation/quantisation/dead zone excluded)")
    return Validation(metrics=without_meaningless(metrics, notes, raw.r), loop=loop, y_model=yd, notes=notes,
                      y_virtual=y_virtual, check=found)

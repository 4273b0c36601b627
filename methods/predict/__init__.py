"""Predict before you deploy: the tuned loop's step response and margins from the experiment's data
alone, with an uncertainty band, for the controller of any method.

Which predictor applies depends on the reference of the experiment:

- a reference that repeats (square waves, sinusoids, multisines, a repeated PRBS): the periodic
  virtual response, period by period (:mod:`methods.predict.periodic`);
- a step (a reference at rest that changes once and settles, or a record with a usable step):
  V-Tiger's virtual response (:mod:`methods.predict.virtual`);
- anything else, open or closed loop: the plant's frequency response estimated from the data
  (:mod:`methods.predict.spectral`, nonparametric) or a low-order output-error model
  (:mod:`methods.predict.parametric`), ``predictor=auto`` taking the one measured as the better on
  the project's simulation families and reporting where the two disagree.

A prediction assumes a linear time-invariant plant: what the data shows of a nonlinearity (a dead
zone, saturation) enters only as the linear behaviour it averages to, and the plant's own notes say
so (``Plant.prediction_caveat``).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.core.step import step_index, step_segment
from methods.predict.common import integrates, settling_band, step_figures_of

if TYPE_CHECKING:
    from methods.vtiger.virtual_model import StepOptions

__all__ = ["PREDICTORS", "choose_predictor", "predict_loop"]

log = logging.getLogger(__name__)

#: The predictors ``predict_loop`` offers (``validate.predictor``).
PREDICTORS = ("auto", "virtual", "periodic", "spectral", "parametric", "none")
#: The least half-width of a band: the resolution below which a difference is not claimed (settling
#: and rise times: two samples).
FLOORS = {"overshoot_pct": 0.25, "gain_margin_db": 0.1, "phase_margin_deg": 0.5}
#: A step segment shorter than this share of the record (a PRBS bit, say) is no step experiment.
MIN_SEGMENT = 0.25


def choose_predictor(data: Experiment) -> str:
    """The predictor that suits ``data``'s reference: periodic, virtual (a step) or parametric."""
    from methods.predict.periodic import period_of

    r = np.asarray(data.r, dtype=float)
    if period_of(r) is not None and data.n // period_of(r) >= 2:
        return "periodic"
    lo, hi, note = step_segment(r, data.average()[1], data.ts)
    usable = not note or ("V-Tiger used the step" in note and hi - lo >= MIN_SEGMENT * data.n)
    if usable and step_index(r[lo:hi]) is not None:
        return "virtual"
    return "parametric"


def predict_loop(data: Experiment, result: TuningResult, predictor: str = "auto", seed: Any = None,
                 theta0: np.ndarray | None = None, step: StepOptions | None = None) -> Prediction | None:
    """The tuned loop of ``result`` predicted from ``data`` (the data the method saw).

    Parameters
    ----------
    data : Experiment
        The experiment after the prefilter.
    result : TuningResult
        Its tuned controller is predicted (a 2-DOF loop: its feedback part; a dead-zone compensator
        is left out, with a note).
    predictor : str
        One of :data:`PREDICTORS`; ``auto`` picks by the reference (see the module doc).
    seed : int or SeedSequence, optional
        The stream of the band's random draws (the pipeline's ``predict`` consumer).
    theta0 : ndarray, optional
        The controller that took closed-loop data (noise replicas pass through it).
    step : StepOptions, optional
        How the virtual response reads step data (a V-Tiger run's own options; the defaults else).

    Returns
    -------
    Prediction or None
        None for ``predictor=none``; a prediction without figures whose note says why where the
        data cannot tell.
    """
    checks.choice(predictor, "validate.predictor", PREDICTORS)
    if predictor == "none":
        return None
    kind = choose_predictor(data) if predictor == "auto" else predictor
    try:
        pred = _run(kind, data, result, seed, theta0, step)
        why = "" if pred is not None else "the data cannot tell (too short, or no excitation)"
    except Exception as err:  # noqa: BLE001 - a prediction is an extra; say why it is missing
        pred, why = None, str(err)
    if pred is None:
        log.warning("no %s prediction from the data: %s", kind, why)
        return Prediction(figures={}, notes=(f"no {kind} prediction of the tuned loop from the data: {why}",))
    pred = _judged(pred, data.ts, integrates(result.controller.tf(result.controller_theta)))
    notes = list(pred.notes)
    if kind in ("spectral", "parametric") and predictor == "auto":
        notes.append(_disagreement(data, result, seed, theta0, pred, kind))
    if result.loop.compensator is not None:
        notes.append("the dead-zone compensator is left out: the prediction is of the linear controller")
    if result.loop.reference is not None:
        notes.append("2-DOF loop: the prediction is of the feedback controller's loop (r enters as in 1-DOF)")
    return replace(pred, notes=tuple(n for n in notes if n))


def settled(y: np.ndarray, integrating: bool, share: float = 0.05, tol: float = 0.01) -> bool:
    """Whether a unit-step response has come to rest by its end (else its settling time and
    overshoot lie beyond what it covers): its last ``share`` stays within ``tol`` (half the 2 %
    band) of its final value, and with integral action that final value is the step's, 1, within 2 %."""
    tail = np.asarray(y, dtype=float)[-max(3, int(share * np.size(y))):]
    final = float(np.mean(tail))
    if not np.all(np.isfinite(tail)) or final == 0:
        return False
    if integrating and abs(final - 1) > 0.02:
        return False
    return bool(np.max(np.abs(tail - final)) <= tol * abs(final))


def _judged(pred: Prediction, ts: float, integrating: bool) -> Prediction:
    """Stability from the margins where the predictor cannot say (a loop with a negative margin
    is unstable), and step figures the horizon cannot tell marked unknown: a response that has not
    settled by the end of what the data covers has no settling time and no final value."""
    figures, bands, unknown, notes = dict(pred.figures), dict(pred.bands), list(pred.unknown), list(pred.notes)
    stable = pred.stable
    sign = figures.pop("low_frequency_sign", 1.0)
    bands.pop("low_frequency_sign", None)
    if stable is None:
        gm, pm = figures.get("gain_margin_db"), figures.get("phase_margin_deg")
        if sign < 0:
            stable = False
            notes.insert(0, "predicted unstable: the loop gain has the wrong sign at low frequency (positive "
                            "feedback there: a slow pole outside the unit circle)")
        elif (gm is not None and gm < 0) or (pm is not None and pm < 0):
            stable = False
        elif gm is not None or pm is not None:
            stable = True
    floors = {**FLOORS, "settling_time_s": 2 * ts, "rise_time_s": 2 * ts}
    bands = {k: (min(lo, figures[k] - floors.get(k, 0.0)), max(hi, figures[k] + floors.get(k, 0.0)))
             for k, (lo, hi) in bands.items() if k in figures}
    if integrating and pred.step_y is not None and stable is not False:
        # integral action: the loop follows the step exactly, so its figures are read about 1, not
        # about the response's last value (a slow creep would otherwise look settled)
        exact = step_figures_of(np.arange(pred.step_y.size) * ts, pred.step_y, None, 1.0, final=1.0)
        for k in ("overshoot_pct", "settling_time_s", "rise_time_s"):
            if k in figures and k in exact:
                shift = exact[k] - figures[k]
                figures[k] = exact[k]
                if k in bands:
                    bands[k] = (bands[k][0] + shift, bands[k][1] + shift)
            elif k in figures:
                figures.pop(k)
                bands.pop(k, None)
    if "settling_time_s" in bands and "overshoot_pct" in bands and pred.step_y is not None:
        # the response's level is known to ± the overshoot's band: that moves the 2 % band's last exit
        level = (bands["overshoot_pct"][1] - bands["overshoot_pct"][0]) / 200
        bands["settling_time_s"] = settling_band(np.arange(pred.step_y.size) * ts, pred.step_y, level,
                                                  bands["settling_time_s"], 1.0 if integrating else None)
    horizon = (pred.step_y.size if pred.step_y is not None else 0) * ts
    if stable is not False and horizon and ("settling_time_s" not in figures or not settled(pred.step_y, integrating)):
        for k in ("settling_time_s", "overshoot_pct", "rise_time_s"):
            figures.pop(k, None)
            bands.pop(k, None)
            if k not in unknown:
                unknown.append(k)
        notes.append(f"settling: longer than the data covers (the predicted loop has not settled {horizon:g} s "
                     "after the step)")
    if stable is False:
        for k in ("settling_time_s", "overshoot_pct", "rise_time_s", "u_peak"):
            figures.pop(k, None)
            bands.pop(k, None)
        if not any(n.startswith("predicted unstable") for n in notes):
            notes.insert(0, "predicted unstable: a margin of the predicted loop is negative")
    return replace(pred, figures=figures, bands=bands, unknown=tuple(unknown), notes=tuple(notes), stable=stable)


def _run(kind: str, data: Experiment, result: TuningResult, seed: Any, theta0: np.ndarray | None,
         step: StepOptions | None) -> Prediction | None:
    """One predictor (each imported when a run uses it)."""
    if kind == "virtual":
        from methods.predict.virtual import virtual_prediction
        from methods.vtiger.virtual_model import StepOptions

        return virtual_prediction(step or StepOptions(), data, result, seed, theta0)
    if kind == "periodic":
        from methods.predict.periodic import period_of, periodic_prediction

        period = period_of(np.asarray(data.r, dtype=float))
        if period is None:
            raise ConfigError("validate.predictor", "periodic: the reference does not repeat within the record")
        return periodic_prediction(data, result, period, seed, theta0)
    if kind == "spectral":
        from methods.predict.spectral import spectral_prediction

        return spectral_prediction(data, result, seed)
    from methods.predict.parametric import parametric_prediction

    return parametric_prediction(data, result, seed)


#: Figures compared between the two arbitrary-data predictors.
_COMPARED = {"overshoot_pct": (3.0, "points"), "phase_margin_deg": (5.0, "deg"), "gain_margin_db": (1.0, "dB")}


def _disagreement(data: Experiment, result: TuningResult, seed: Any, theta0: np.ndarray | None, pred: Prediction,
                 kind: str) -> str:
    """Where the other arbitrary-data predictor disagrees with ``pred`` by more than the tolerances."""
    other = "spectral" if kind == "parametric" else "parametric"
    try:
        alt = _run(other, data, result, seed, theta0, None)
    except Exception:  # noqa: BLE001 - a cross-check that fails says so below, it never fails the prediction
        alt = None
    if alt is None:
        return f"the {other} predictor gave nothing to compare with"
    far = []
    for k, (tol, unit) in _COMPARED.items():
        a, b = pred.figures.get(k), alt.figures.get(k)
        if a is not None and b is not None and abs(a - b) > tol:
            far.append(f"{k} {a:.3g} vs {b:.3g} {unit}")
    if not far:
        return f"the {other} predictor agrees (overshoot within 3 points, PM 5 deg, GM 1 dB)"
    return f"the {other} predictor disagrees: " + ", ".join(far)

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
from methods.core.analysis import has_integrator
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.core.step import period_of, step_index, step_segment
from methods.predict.common import settling_band, step_figures_of

if TYPE_CHECKING:
    from methods.vtiger.virtual_model import StepOptions

__all__ = ["PREDICTORS", "candidates", "choose_predictor", "combine", "predict_loop"]

log = logging.getLogger(__name__)

#: The predictors ``predict_loop`` offers (``validate.predictor``).
PREDICTORS = ("auto", "virtual", "periodic", "spectral", "parametric", "none")
#: The least half-width of a band: the resolution below which a difference is not claimed (settling
#: and rise times: two samples).
FLOORS = {"overshoot_pct": 0.25, "gain_margin_db": 0.1, "phase_margin_deg": 0.5}
#: Figures that cannot be negative (their bands stop at 0).
NONNEGATIVE = ("overshoot_pct", "settling_time_s", "rise_time_s", "u_peak", "J")
#: A step segment shorter than this share of the record (a PRBS bit, say) is no step experiment.
MIN_SEGMENT = 0.25


def choose_predictor(data: Experiment) -> str:
    """The predictor that suits ``data``'s reference: periodic, virtual (a step) or parametric."""
    r = np.asarray(data.r, dtype=float)
    if period_of(r) is not None and data.n // period_of(r) >= 2:
        return "periodic"
    lo, hi, note = step_segment(r, data.average()[1], data.ts)
    usable = not note or ("V-Tiger used the step" in note and hi - lo >= MIN_SEGMENT * data.n)
    if usable and step_index(r[lo:hi]) is not None:
        return "virtual"
    return "parametric"


def candidates(data: Experiment) -> tuple[str, ...]:
    """The predictors ``auto`` combines for ``data``, the one its reference suits first
    (:func:`choose_predictor`), then the output-error model, which reads any data."""
    first = choose_predictor(data)
    return (first,) if first == "parametric" else (first, "parametric")


def predict_loop(data: Experiment, result: TuningResult, predictor: str = "auto", seed: Any = None,
                 theta0: np.ndarray | None = None, step: StepOptions | None = None,
                 target: np.ndarray | None = None) -> Prediction | None:
    """The tuned loop of ``result`` predicted from ``data`` (the data the method saw).

    Parameters
    ----------
    data : Experiment
        The experiment after the prefilter.
    result : TuningResult
        Its tuned controller is predicted (a 2-DOF loop: its feedback part; a dead-zone compensator
        is left out, with a note).
    predictor : str
        One of :data:`PREDICTORS`; ``auto`` combines the predictors that can read the data, figure
        by figure (:func:`combine`).
    seed : int or SeedSequence, optional
        The stream of the band's random draws (the pipeline's ``predict`` consumer).
    theta0 : ndarray, optional
        The controller that took closed-loop data (noise replicas pass through it, and J0 is
        predicted for it).
    step : StepOptions, optional
        How the virtual response reads step data (a V-Tiger run's own options; the defaults else).
    target : ndarray, optional
        M r over the record on the data's scale: the predicted J (and J0) are against it.

    Returns
    -------
    Prediction or None
        None for ``predictor=none``; a prediction without figures whose note says why where the
        data cannot tell.
    """
    checks.choice(predictor, "validate.predictor", PREDICTORS)
    if predictor == "none":
        return None
    kinds = candidates(data) if predictor == "auto" else (predictor,)
    integrating = has_integrator(result.controller.tf(result.controller_theta))
    found: dict[str, Prediction] = {}
    missing: list[str] = []
    seeds = _streams(seed, len(kinds) + 1) if predictor == "auto" else [seed]
    for kind, stream in zip(kinds, seeds[:len(kinds)], strict=True):
        try:
            pred = _run(kind, data, result, stream, theta0, step, target)
            why = "" if pred is not None else "the data cannot tell (too short, or no excitation)"
        except Exception as err:  # noqa: BLE001 - a prediction is an extra; say why it is missing
            pred, why = None, str(err)
        if pred is None:
            missing.append(f"no {kind} prediction of the tuned loop from the data: {why}")
            continue
        found[kind] = _judged(pred, data.ts, integrating)
    if not found:
        for note in missing:
            log.warning("%s", note)
        return Prediction(figures={}, notes=tuple(missing))
    if len(found) > 1 and "virtual" in found and any(n.startswith("the step data:") for n in found["virtual"].notes):
        # the virtual response is exact only for step data that is steady at its ends (A6)
        found.pop("virtual")
        missing.append("virtual: left out, its step data is not at rest before the step or not steady at its end "
                       "(assumption A6), so its response is not exact")
    pred = combine(found, kinds) if len(found) > 1 else next(iter(found.values()))
    notes = list(pred.notes) + missing
    if kinds == ("parametric",) and predictor == "auto":
        notes.append(_disagreement(data, result, seeds[-1], theta0, pred, "parametric"))
    if result.loop.compensator is not None:
        notes.append("the dead-zone compensator is left out: the prediction is of the linear controller")
    if result.loop.reference is not None:
        notes.append("2-DOF loop: the prediction is of the feedback controller's loop (r enters as in 1-DOF)")
    return _unstable_without_figures(replace(pred, notes=tuple(n for n in notes if n)))


def _streams(seed: Any, n: int) -> list[Any]:
    """``n`` independent streams from ``seed`` (an int, a SeedSequence or None: unseeded)."""
    if seed is None:
        return [None] * n
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return list(ss.spawn(n))


def agree(key: str, a: float, b: float, band_a: tuple[float, float], band_b: tuple[float, float]) -> bool:
    """Two predictions of one figure agree when their bands overlap or they differ by less than the
    tolerance a user would still call right (:data:`methods.predict.common.TOLERANCES`)."""
    from methods.predict.common import tolerance

    return abs(a - b) <= tolerance(key, max(abs(a), abs(b))) or (band_a[0] <= band_b[1] and band_b[0] <= band_a[1])


def combine(found: dict[str, Prediction], order: tuple[str, ...]) -> Prediction:
    """One prediction from several, figure by figure.

    For each figure the predictors that give it are compared: where they agree, the one with the
    narrowest band gives it; where they disagree, the first in ``order`` (the one the reference
    suits) gives the value and the band is widened to hold every predictor's band, with a note. A
    figure is unknown only when no predictor gives it. J and J0 come from one predictor together
    (their ratio is the verdict's). Stability is the predictors' where they agree; where they
    disagree, unstable (the cautious reading), with a note.
    """
    from methods.predict.common import FIGURES

    kinds = [k for k in order if k in found]
    figures: dict[str, float] = {}
    bands: dict[str, tuple[float, float]] = {}
    chosen: dict[str, str] = {}
    far: list[str] = []
    for key in FIGURES:
        if key in ("J", "J0"):
            continue
        have = [k for k in kinds if key in found[k].figures]
        if not have:
            continue
        value = {k: float(found[k].figures[key]) for k in have}
        band = {k: found[k].bands.get(key, (value[k], value[k])) for k in have}
        width = {k: band[k][1] - band[k][0] if key in found[k].bands else np.inf for k in have}  # (no band: unknown)
        if all(agree(key, value[have[0]], value[k], band[have[0]], band[k]) for k in have[1:]):
            pick = min(have, key=lambda k: (width[k], have.index(k)))
            lo, hi = band[pick]
        else:
            pick = have[0]
            lo, hi = min(b[0] for b in band.values()), max(b[1] for b in band.values())
            far.append(f"{key} " + " vs ".join(f"{value[k]:.3g} ({k})" for k in have))
        figures[key], chosen[key] = value[pick], pick
        if np.isfinite(width[pick]) or len(have) > 1:
            bands[key] = (lo, hi)
    _costs(found, kinds, figures, bands, chosen, far)
    unknown = tuple(dict.fromkeys(k for p in found.values() for k in p.unknown if k not in figures))
    verdicts = [(k, found[k].stable) for k in kinds if found[k].stable is not None]
    stable = verdicts[0][1] if verdicts else None
    notes: list[str] = []
    if len({v for _, v in verdicts}) > 1:  # (the cautious one: a loop one predictor sees unstable is not safe)
        stable = False
        notes.append("the predictors disagree on stability: " + ", ".join(
            f"{k} {'stable' if v else 'unstable'}" for k, v in verdicts) + "; unstable is reported, the cautious "
            "reading")
    if far:
        notes.append("the predictors disagree (the band holds both): " + "; ".join(far))
    step_from = next((chosen[k] for k in ("overshoot_pct", "settling_time_s") if k in chosen), kinds[0])
    by = {k: [f for f, c in chosen.items() if c == k] for k in kinds}
    notes.insert(0, "figures from " + "; ".join(f"{k}: {', '.join(v)}" for k, v in by.items() if v))
    for k in kinds:
        notes.extend(f"{k}: {n}" for n in found[k].notes)
    main, shape = found[kinds[0]], found[step_from]
    source = " + ".join(found[k].source for k in kinds if by[k]) or main.source
    window = found[chosen["J"]].cost_window if "J" in chosen else None
    return replace(main, figures=figures, bands=bands, unknown=unknown, stable=stable, notes=tuple(notes),
                   source=source, step_y=shape.step_y, step_u=shape.step_u, cost_window=window)


def _costs(found: dict[str, Prediction], kinds: list[str], figures: dict, bands: dict, chosen: dict,
           far: list[str]) -> None:
    """J and J0 from the predictor whose window covers the most of the record, the narrowest band of
    those (J of different stretches cannot be compared; their ratios J/J0 can, and a disagreement
    is noted)."""
    have = [k for k in kinds if "J" in found[k].figures]
    if not have:
        return
    span = {k: (lambda w: 0 if w is None else w[1] - w[0])(found[k].cost_window) for k in have}
    width = {k: (lambda b: b[1] - b[0] if b else np.inf)(found[k].bands.get("J")) for k in have}
    pick = max(have, key=lambda k: (span[k], -width[k], -have.index(k)))  # (the longest, then the narrowest)
    f = found[pick]
    figures["J"], chosen["J"] = float(f.figures["J"]), pick
    if "J" in f.bands:
        bands["J"] = f.bands["J"]
    if "J0" in f.figures:
        figures["J0"] = float(f.figures["J0"])
    ratios = {k: found[k].figures["J"] / found[k].figures["J0"] for k in have if found[k].figures.get("J0")}
    if len(ratios) > 1 and pick in ratios and max(ratios.values()) > (1 + RATIO) * min(ratios.values()) and \
            min(ratios.values()) < 1 <= max(ratios.values()):
        # one predictor says better, another not: the band of J holds both (the verdict is then suspect)
        far.append("J/J0 " + " vs ".join(f"{v:.3g} ({k})" for k, v in ratios.items()))
        lo, hi = bands.get("J", (figures["J"], figures["J"]))
        bands["J"] = (min(lo, figures["J0"] * min(ratios.values())), max(hi, figures["J0"] * max(ratios.values())))


#: J/J0 ratios of two predictors that differ by more than this share, on either side of 1, disagree.
RATIO = 0.10


def _unstable_without_figures(pred: Prediction) -> Prediction:
    """A loop predicted unstable has no step figures, margins or J: it is reported as unstable."""
    from methods.predict.common import MARGINS, STEP

    if pred.stable is not False:
        return pred
    drop = (*STEP, *MARGINS, "J")
    return replace(pred, figures={k: v for k, v in pred.figures.items() if k not in drop},
                   bands={k: v for k, v in pred.bands.items() if k not in drop},
                   unknown=tuple(k for k in pred.unknown if k not in drop))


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
    bands = {k: (max(lo, 0.0) if k in NONNEGATIVE else lo, hi) for k, (lo, hi) in bands.items()}
    return replace(pred, figures=figures, bands=bands, unknown=tuple(unknown), notes=tuple(notes), stable=stable)


def _run(kind: str, data: Experiment, result: TuningResult, seed: Any, theta0: np.ndarray | None,
         step: StepOptions | None, target: np.ndarray | None = None) -> Prediction | None:
    """One predictor (each imported when a run uses it)."""
    if kind == "virtual":
        from methods.predict.virtual import virtual_prediction
        from methods.vtiger.virtual_model import StepOptions

        return virtual_prediction(step or StepOptions(), data, result, seed, theta0, target)
    if kind == "periodic":
        from methods.predict.periodic import periodic_prediction

        period = period_of(np.asarray(data.r, dtype=float))
        if period is None:
            raise ConfigError("validate.predictor", "periodic: the reference does not repeat within the record")
        return periodic_prediction(data, result, period, seed, theta0, target)
    if kind == "spectral":
        from methods.predict.spectral import spectral_prediction

        return spectral_prediction(data, result, seed)
    from methods.predict.parametric import parametric_prediction

    return parametric_prediction(data, result, seed, target, theta0)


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

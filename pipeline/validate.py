"""The validate stage: the closed loop with the tuned controller, and its figures.

Metric names (DESIGN.md): ``J`` = Σ(y − M r)² of the validation run, ``J0`` the same for the initial
closed-loop experiment, ``overshoot_pct``, ``settling_time_s`` (2 %), ``rise_time_s`` (10–90 %)
from python-control's ``step_info`` when the reference is a step, ``gain_margin_db`` and
``phase_margin_deg`` of the loop G·C and ``closed_loop_stable`` from the closed-loop poles (roots of
the characteristic polynomial, never a sum of transfer-function objects), and the control effort
``u_rms``, ``u_peak``. A figure that does not apply is absent, not zero.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field

import numpy as np

from methods.base import TuningResult
from methods.transfer import DiscreteTF
from pipeline.experiment import Experiment
from pipeline.loop import LoopData, closed_loop_poles
from plants.base import Plant

log = logging.getLogger(__name__)

#: Offset of the validation run's noise seed from the initial experiment's (independent noise).
VALIDATION_SEED_OFFSET = 1


@dataclass(frozen=True, eq=False)
class Validation:
    """Metrics and signals of the validate stage."""

    metrics: dict[str, float]
    loop: LoopData | None
    y_model: np.ndarray | None
    notes: list[str] = field(default_factory=list)
    #: the method's virtual prediction of the validated loop's output (V-Tiger), on the data's scale
    y_virtual: np.ndarray | None = None


def tracking_cost(y: np.ndarray, r: np.ndarray, m: DiscreteTF | None) -> tuple[float | None, np.ndarray | None]:
    """J = Σ (y − M r)² and M r (None when there is no reference model)."""
    if m is None:
        return None, None
    yd = m.filter(r)
    e = y - yd
    if not np.all(np.isfinite(e)):
        return None, yd
    return float(e @ e), yd


def step_metrics(t: np.ndarray, y: np.ndarray, start: float, baseline: float = 0.0) -> dict[str, float]:
    """Overshoot, 2 % settling and 10–90 % rise time of a step response starting at ``start``."""
    import control

    k0 = int(np.searchsorted(t, start - 1e-12))
    tt = t[k0:] - t[k0]
    yy = y[k0:] - baseline
    if tt.size < 3 or not np.all(np.isfinite(yy)):
        return {}
    tail = max(3, tt.size // 50)
    final = float(np.mean(yy[-tail:]))
    if abs(final) < 1e-12:
        return {}
    info = control.step_info(yy, timepts=tt, final_output=final)
    out = {"overshoot_pct": float(info["Overshoot"]), "settling_time_s": float(info["SettlingTime"]),
           "rise_time_s": float(info["RiseTime"])}
    return {k: v for k, v in out.items() if np.isfinite(v)}


def judged_step_metrics(t: np.ndarray, y: np.ndarray, y_true: np.ndarray | None, start: float,
                        prefix: str = "") -> dict[str, float]:
    """Step figures of a loop, each relative to the operating point before the step.

    They are taken from the output without measurement noise (``y_true``) when the simulation
    knows it: the overshoot is a peak and the settling time the last exit from a 2 % band, so on a
    noisy measurement they grade the noise, not the loop. The figures of the measured ``y`` are
    then added as ``measured_*``.
    """
    def figures(x: np.ndarray) -> dict[str, float]:
        k0 = int(np.searchsorted(t, start - 1e-12))
        base = float(np.mean(x[:k0])) if k0 > 0 else 0.0
        return step_metrics(t, x, start, base)

    if y_true is None:
        return {f"{prefix}{k}": v for k, v in figures(y).items()}
    out = {f"{prefix}{k}": v for k, v in figures(y_true).items()}
    if np.any(y != y_true):
        out.update({f"{prefix}measured_{k}": v for k, v in figures(y).items()})
    return out


def loop_metrics(g: DiscreteTF, c: DiscreteTF, points: int = 4000) -> dict[str, float]:
    """Closed-loop stability and the gain/phase margins of the loop L = G C.

    Stability comes from the roots of the characteristic polynomial. The margins are
    python-control's, computed on the loop's frequency response (an FRD) over 5 decades below the
    Nyquist frequency, with G(e^{jω}) and C(e^{jω}) evaluated separately and multiplied: one
    polynomial (or state-space) product with poles at z = 1 in both factors, as in a PID on an
    integrating plant, loses all accuracy at low frequency and yields spurious crossings.
    """
    import control

    poles = closed_loop_poles(g, c)
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    out = {"closed_loop_stable": float(rho < 1.0), "closed_loop_pole_radius": rho}
    nyquist = np.pi / g.ts
    w = np.logspace(np.log10(nyquist) - 5, np.log10(nyquist * 0.9999), points)
    with np.errstate(all="ignore"):
        lw = g.freqresp(w) * c.freqresp(w)
    ok = np.isfinite(lw)
    if ok.sum() < 2:
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, *_ = control.stability_margins(control.frd(lw[ok], w[ok]))
    if np.isfinite(gm) and gm > 0:
        out["gain_margin_db"] = float(20 * np.log10(gm))
    if np.isfinite(pm):
        out["phase_margin_deg"] = float(pm)
    return out


def effort(u: np.ndarray) -> dict[str, float]:
    if not np.all(np.isfinite(u)):
        return {}
    return {"u_rms": float(np.sqrt(np.mean(u ** 2))), "u_peak": float(np.max(np.abs(u)))}


def initial_metrics(exp: Experiment, m: DiscreteTF | None) -> dict[str, float]:
    """J0 (and J0_track = Σ(y0 − r)²) of a closed-loop initial experiment."""
    if exp.meta.get("loop") != "closed":
        return {}
    out = {}
    j0, _ = tracking_cost(exp.y, exp.r, m)
    if j0 is not None:
        out["J0"] = j0
    e = exp.y - exp.r
    out["J0_track"] = float(e @ e)
    return out


def step_index(r: np.ndarray) -> int | None:
    """The sample where a step-like reference (constant, then one change that settles: a step or
    a filtered step; or non-zero from the first sample, a step from rest at zero) leaves its rest;
    None for any other reference."""
    from methods.vtiger import steady_state_problems

    r = np.asarray(r, dtype=float)
    changes = np.flatnonzero(np.abs(np.diff(r)) > 1e-12 * max(1.0, np.abs(r).max()))
    if changes.size == 0:
        return 0 if np.any(r) else None  # a step at the first sample, from rest at zero
    if steady_state_problems(r, "r"):
        return None
    return int(changes[0] + 1)


def predict_from_data(exp: Experiment, result: TuningResult, m: DiscreteTF | None,
                      method=None) -> dict[str, float]:
    """V-Tiger's virtual response of the tuned controller from step data, as ``predicted_*`` figures.

    Only for a step-like reference (at rest, then one change that settles: a step, or a filtered
    step) and a controller without a compensator. A repeated experiment is averaged first. When
    ``method`` is V-Tiger, its data options (``steady_window_s``, ``max_frf_error``, ``hold``) are used.
    """
    import copy

    from methods.vtiger import VTiger

    if step_index(exp.r) is None or result.extras.get("compensator") is not None:
        return {}  # not a settling step: the periodic extension does not apply
    u, y = exp.average()
    exp = exp.with_(u=u, y=y)
    vt = copy.copy(method) if isinstance(method, VTiger) else VTiger()
    vt.rest_tolerance = np.inf
    try:
        step = vt.step_data(exp)
        ev = vt.evaluate(exp, result.controller, result.controller_theta, step, want_u=True, precise=True)
    except Exception as err:  # noqa: BLE001 - a prediction is an extra; say why it is missing
        log.warning("no virtual prediction from the recorded data: %s", err)
        return {}
    out = {"predicted_overshoot_pct": ev["overshoot_pct"][0], "predicted_settling_time_s": ev["settling_time_s"][0],
           "predicted_rise_time_s": ev["rise_time_s"][0], "predicted_gain_margin_db": ev["gain_margin_db"][0],
           "predicted_phase_margin_deg": ev["phase_margin_deg"][0]}
    if m is not None:
        y = ev["y"][0, step["pad"]:] + step["rest"][1]
        j, _ = tracking_cost(y, exp.r, m)
        if j is not None:
            out["predicted_J"] = j
    return {k: float(v) for k, v in out.items() if np.isfinite(v)}


def validate(plant: Plant, exp: Experiment, result: TuningResult, m: DiscreteTF | None,
             reference: np.ndarray | None = None, seed: int | None = None,
             is_step: bool | None = None, step_start: float | None = None, data: Experiment | None = None,
             warmup_s: float = 0.0, repeats: int = 1, method=None) -> Validation:
    """Run the tuned loop on ``plant`` and compute its metrics.

    Parameters
    ----------
    reference : ndarray, optional
        Reference of the validation run (default: that of the initial experiment).
    seed : int, optional
        Noise seed of the validation run.
    data : Experiment, optional
        The prefiltered data the method saw (its operating point maps a virtual prediction back).
    warmup_s : float
        The loop runs this long at r(0) before the validation run is recorded (as acquire did).
    repeats : int
        Average this many validation runs with independent noise (time-synchronous, like the data).
    method : Method, optional
        The tuning method (its data options shape the virtual prediction on recorded data).
    """
    metrics = initial_metrics(exp, m)
    recorded_step = step_index(exp.r) if exp.meta.get("recorded") else None
    if (exp.meta.get("is_step") or recorded_step is not None) and exp.meta.get("loop") == "closed":
        # the initial controller's own step figures (from the average when the runs were repeated)
        y0 = exp.average()[1]
        start = exp.meta.get("step_start", 0.0) if recorded_step is None else float(exp.t[recorded_step])
        metrics.update(judged_step_metrics(exp.t, y0, exp.y_true, start, prefix="initial_"))
    metrics["tune_time_s"] = float(result.tune_time_s)
    metrics.update(result.metrics)
    notes: list[str] = []
    c = result.controller_tf
    notes.extend(result.extras.get("warnings", []))
    if not plant.simulated:
        notes.append("recorded data without a simulator: no closed-loop validation run")
        predicted = predict_from_data(exp, result, m, method)
        if predicted:
            metrics.update(predicted)
            notes.append("predicted_* figures are the virtual closed-loop response of the tuned controller "
                         "computed from the recorded step data (V-Tiger, eqs 7-9), not measurements")
        return Validation(metrics=metrics, loop=None, y_model=None, notes=notes)
    from pipeline.acquire import run_loop

    r = exp.r if reference is None else reference
    pref = data
    n_warm = int(round(warmup_s / exp.ts))
    comp = result.extras.get("compensator")
    data = run_loop(plant, c, r, seed, n_warm, compensator=comp)
    if repeats > 1:
        runs = [data] + [run_loop(plant, c, r, (seed or 0) + 1000 * i, n_warm, compensator=comp) for i in range(1, repeats)]
        mean = lambda key: np.mean([getattr(d, key) for d in runs], axis=0)  # noqa: E731
        data = LoopData(r=data.r, u=mean("u"), y=mean("y"), y_true=None if data.y_true is None else mean("y_true"))
        notes.append(f"validation figures are from the time-synchronous average of {repeats} runs")
    j, yd = tracking_cost(data.y, data.r, m)
    if j is not None:
        metrics["J"] = j
    elif m is not None:
        notes.append("the tuned closed loop diverged in simulation: J is not defined")
    if (exp.meta.get("is_step") if is_step is None else is_step):
        start = exp.meta.get("step_start", 0.0) if step_start is None else step_start
        metrics.update(judged_step_metrics(exp.t, data.y, data.y_true, start))
    metrics.update(effort(data.u))
    virtual, y_virtual = result.extras.get("virtual_y"), None
    if virtual is not None and reference is None:
        # the method's prediction of this very loop from the one-shot data (V-Tiger)
        offset = float(((pref.meta if pref is not None else {}).get("operating_point") or {}).get("y", 0.0))
        y = data.y if data.y_true is None else data.y_true
        n = min(virtual.size, y.size)
        y_virtual = np.full(y.size, np.nan)
        y_virtual[:n] = virtual[:n] + offset
        metrics["virtual_error_max"] = float(np.max(np.abs(y[:n] - y_virtual[:n])))
    g = plant.linear_model()
    if g is not None:
        metrics.update(loop_metrics(g, c))
        if metrics.get("closed_loop_stable") == 0.0:
            notes.append("the tuned closed loop is unstable (largest closed-loop pole radius "
                         f"{metrics['closed_loop_pole_radius']:.6f}); its figures cover the simulated horizon only")
        if not getattr(plant, "is_linear", True):
            notes.append("margins and stability are those of the plant's linear part "
                         "(saturation/quantisation/dead zone excluded)")
    return Validation(metrics=metrics, loop=data, y_model=yd, notes=notes, y_virtual=y_virtual)

"""The verdict of a run that completed: did the tuning give a usable, better controller, and what
shows it?

A run that finishes (status ok) may still have a bad result, and says so: ``summary.json`` gets
``verdict`` and ``reasons``, the console a WARNING line, the MLflow run a tag, a sweep's table a
column. The verdicts, worst first:

* ``unstable``: the tuned loop is unstable (closed-loop poles of the linear model, or a data-based
  prediction of an unstable loop);
* ``suspect``: the figures cannot be trusted, or nothing shows that the tuned loop is better: the
  output hardly moved in a closed loop, the actuator saturated most of the time, the optimiser
  never left its start point, no candidate met the method's constraints, a prediction (the
  method's own, or the data-based one) missed the validated loop, or, for recorded data, the
  prediction cannot tell the tuned loop from the initial one (its band of J straddles J0) or
  there is no prediction at all;
* ``no_better``: the tuned loop is not better than the initial one (J ≥ J0; for recorded data the
  predicted J ≥ the predicted J0; for a method without a reference model a settling time no shorter);
* ``improved``: better, with evidence: a validation run, or a prediction whose band of J (of the
  settling time, for a method without a reference model) lies below the initial loop's.

Exit code 0 stays for every completed run; ``fail_on`` (or ``strict=true``) turns chosen verdicts
into exit 1 for scripted use (:attr:`pipeline.config.schema.Settings.failing`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from methods.core.results import TuningResult
from methods.predict.virtual import noise_level
from pipeline.config.schema import VERDICTS
from pipeline.stages.prediction import band_text, described

#: Worst first.
RANK = {"unstable": 3, "suspect": 2, "no_better": 1, "improved": 0}
#: A method's virtual response may miss the validated loop by the 2 % band plus this many times
#: the data's noise (which the virtual response carries) before the run is suspect.
VIRTUAL_NOISE = 4.0


@dataclass(frozen=True)
class Verdict:
    """One word and the reasons for it."""

    verdict: str
    reasons: tuple[str, ...] = ()

    @property
    def bad(self) -> bool:
        return self.verdict != "improved"


def judge(metrics: Mapping[str, float], result: TuningResult | None, loop: Any, data: Any,
          input_range: tuple[float, float] | None, theta0: np.ndarray | None, method_name: str,
          dead_zone: bool = False, linear: bool = True, expected: np.ndarray | None = None) -> Verdict:
    """The verdict of a completed run from its figures.

    Parameters
    ----------
    metrics : mapping
        The run's metrics (``summary.json``).
    result : TuningResult
    loop : LoopData or None
        The validation run (None for recorded data).
    data : Experiment
        The initial experiment as acquired.
    input_range : (lo, hi) or None
        The actuator's limits, for the saturation check.
    theta0 : ndarray or None
        The initial gains (None: unknown).
    method_name : str
    dead_zone : bool
        Whether the plant has an input dead zone (the "hardly moves" reason then names it).
    linear : bool
        Whether the simulated plant is linear: the data-based prediction assumes it, so only then is
        its miss a reason (on a nonlinear plant the miss is a note beside the plant's caveat).
    expected : ndarray or None
        M r over the validation run's reference, what the loop is asked to do: the output is
        said to hardly move against its range (a slow M asks little of a broadband reference),
        else against the reference's.
    """
    found: dict[str, list[str]] = {v: [] for v in VERDICTS}
    m = metrics
    recorded = loop is None
    if m.get("closed_loop_stable") == 0.0:
        found["unstable"].append(f"the tuned loop is unstable (closed-loop pole radius "
                                 f"{m.get('closed_loop_pole_radius', float('nan')):.6f})")
    if m.get("predicted_stable") == 0.0 and recorded:  # (a simulator's run outranks the prediction)
        found["unstable"].append("predicted unstable from the data")
    _movement(found, data, loop, dead_zone, expected)
    if loop is not None and input_range is not None and np.all(np.isfinite(loop.u)):
        lo, hi = input_range
        span = hi - lo
        at_limit = float(np.mean((loop.u <= lo + 1e-9 * span) | (loop.u >= hi - 1e-9 * span)))
        if at_limit > 0.5:
            found["suspect"].append(f"the actuator saturated {100 * at_limit:.0f} % of the validation run")
    if result is not None and method_name != "none":
        _search(found, result, theta0)
    if m.get("feasible") == 0.0:
        found["suspect"].append("no candidate met every constraint of the method (the least infeasible one is used)")
    if "virtual_error_max" in m and data is not None:
        # the virtual response carries the data's noise: a miss counts beyond the 2 % band of the
        # step plus four times that noise (the largest excursion of a noisy record)
        step = float(np.ptp(data.r)) or 1.0
        noise = VIRTUAL_NOISE * noise_level(data.average()[1])
        if m["virtual_error_max"] > 0.02 * step + noise:
            found["suspect"].append("the method's prediction misses the validated loop by "
                                    f"{m['virtual_error_max']:.3g} (more than the 2 % band of the step"
                                    + (f" and {VIRTUAL_NOISE:g} times the data's noise, {noise:.3g} in all)"
                                       if noise else ")"))
    if m.get("prediction_missed") and linear:
        found["suspect"].append("the data-based prediction misses the validated loop beyond the tolerances (see "
                                "the notes): do not trust it for this plant without a validation run")
    if recorded and not found["unstable"]:
        _evidence(found, m, method_name)
    elif not recorded:
        _comparison(found, m)
    worst = max((v for v in VERDICTS if found[v]), key=RANK.get, default="improved")
    reasons = tuple(r for v in sorted(VERDICTS, key=RANK.get, reverse=True) for r in found[v])
    if worst == "improved" and recorded:
        reasons = (prediction_line(m),)
    return Verdict(worst, reasons)


def prediction_line(m: Mapping[str, float]) -> str:
    """"predicted overshoot 31 % [25, 38], settling 2.1 s [1.9, 2.4], ..." from a run's metrics."""
    return described(m) or "nothing predicted"


def _movement(found: dict, data: Any, loop: Any, dead_zone: bool, expected: np.ndarray | None = None) -> None:
    """The output hardly moves in a closed loop (where y and r share a unit): the plant never left
    its dead zone (a plant with one), or the loop barely responds. Measured against what the loop
    is asked to do, M r (``expected``) where it is known for that reference, else r."""
    closed = data is not None and (data.meta or {}).get("loop") == "closed"
    for what, exp in (("initial experiment", data if closed else None), ("validation run", loop)):
        if exp is None or not np.all(np.isfinite(exp.y)):
            continue
        asked = expected if expected is not None and loop is not None and np.shape(exp.r) == np.shape(loop.r) \
            and np.array_equal(exp.r, loop.r) else None
        # (ranges from the rest at 0 the loop starts from: a step at the first sample moves r from 0)
        ref = float(np.ptp(np.r_[0.0, exp.r if asked is None else asked]))
        out = float(np.ptp(np.r_[0.0, exp.y]))
        if ref > 0 and out < 0.05 * ref:
            why = ": the plant may never have left its dead zone" if dead_zone else \
                ": the loop barely responds to its reference (its figures say little)"
            against = "the reference's" if asked is None else "the reference model's response's"
            found["suspect"].append(f"the output hardly moves in the {what} (range {out:.3g} against "
                                    f"{against} {ref:.3g}){why}")


def _search(found: dict, result: TuningResult, theta0: np.ndarray | None) -> None:
    """The optimiser stopped at its first point."""
    h = np.asarray(result.history, dtype=float)
    if h.size > 2 and np.all(h == h[0]) and theta0 is not None and theta0.size == result.controller_theta.size \
            and np.allclose(result.controller_theta, theta0):
        found["suspect"].append(f"the optimiser never left its start point (best cost {h[0]:.4g} from the first "
                                "iteration): the data may not constrain the parameters")


def _against(found: dict, m: Mapping[str, float], key: str, label: str, unit: str, initial: float,
             which: str) -> None:
    """A predicted figure (lower is better) and its band against the initial loop's: ``no_better``
    where the figure is not below it, ``suspect`` where only its band reaches it."""
    value, hi = m[f"predicted_{key}"], m.get(f"predicted_{key}_hi", m[f"predicted_{key}"])
    text = f"predicted {label}{band_text(value, m.get(f'predicted_{key}_lo'), hi, unit)}"
    if value >= initial:
        found["no_better"].append(f"{text} is not below the initial controller's {which}")
    elif hi >= initial:
        found["suspect"].append(f"the prediction cannot tell the tuned loop from the initial one: {text} reaches the "
                                f"{which}")


def _comparison(found: dict, m: Mapping[str, float]) -> None:
    """A validated run: better than the initial controller by the method's own reference, J, else
    the step figures."""
    j = m.get("J")
    if j is not None and "J0" in m:
        if j >= m["J0"]:
            found["no_better"].append(f"J = {j:.4g} is not below the initial controller's J0 = {m['J0']:.4g}")
        return
    ts, ts0 = m.get("settling_time_s"), m.get("initial_settling_time_s")
    if ts is not None and ts0 is not None:
        if ts >= ts0:
            found["no_better"].append(f"settling time {ts:.3g} s is not below the initial controller's {ts0:.3g} s")
    elif j is None:  # (no criterion, no settling times to compare: nothing shows it better)
        found["suspect"].append("nothing shows the tuned loop better than the initial one: no J (J0 negligible, or "
                                "no reference model) and no settling times to compare")


def _evidence(found: dict, m: Mapping[str, float], method_name: str) -> None:
    """Recorded data: only a prediction can show the tuned loop better, and only where its band lies
    on the right side of the initial loop's figure (J0 predicted by the same predictor over the same
    stretch of the record, else the measured J0; for a method without a reference model the
    initial loop's settling time)."""
    if not any(k.startswith("predicted_") for k in m):
        found["suspect"].append("recorded data: no data-based prediction of the tuned loop (validate.predictor=none, "
                                "or the data cannot tell), so nothing checks it before it is switched on")
        return
    j = m.get("predicted_J")
    j0 = m.get("predicted_J0", m.get("J0"))
    if j is not None and j0 is not None:
        _against(found, m, "J", "J = ", "", j0, f"{'predicted J0' if 'predicted_J0' in m else 'J0'} = {j0:.4g}")
        return
    ts0 = m.get("initial_settling_time_s")
    if "predicted_settling_time_s" in m and ts0 is not None and "J0" not in m:
        _against(found, m, "settling_time_s", "settling ", "s", ts0, f"settling time of {ts0:.3g} s")
        return
    if method_name != "none":
        found["suspect"].append("recorded data: the prediction gives no figure to compare with the initial loop's "
                                "(no predicted J or settling time), so nothing shows the tuned loop is better")


def judge_mimo(metrics: Mapping[str, float], validated: bool = True) -> Verdict:
    """The verdict of a multivariable plant's run (:mod:`pipeline.stages.mimo`): ``unstable`` when a
    pole of the whole tuned loop lies outside the unit circle; ``suspect`` when a loop has not
    settled within the validation's horizon (its figures are unknown); ``no_better`` when J is not
    below the initial controller's J0 (a closed-loop experiment); else ``improved``. Recorded data
    (``validated`` false) is ``suspect``: nothing shows the tuned loop stable or better."""
    if not validated:
        return Verdict("suspect", ("recorded multivariable data: no simulator and no prediction of a multivariable "
                                   "loop show the tuned loop stable or better; validate it on the plant",))
    if metrics.get("closed_loop_stable") != 1.0:
        return Verdict("unstable", (f"the tuned multivariable loop is unstable: closed-loop pole radius "
                                    f"{metrics.get('closed_loop_pole_radius', float('nan')):.6g} >= 1",))
    loose = sorted(k for k, v in metrics.items() if k.startswith("settling_time_s_") and not np.isfinite(v))
    if loose:
        return Verdict("suspect", tuple(f"loop {k.rsplit('_', 1)[1]} does not settle within the validation's horizon"
                                        for k in loose))
    if "J0" in metrics and metrics["J"] >= metrics["J0"]:
        return Verdict("no_better", (f"J = {metrics['J']:.4g} is not below the initial controller's "
                                     f"J0 = {metrics['J0']:.4g}",))
    return Verdict("improved")

"""The verdict of a run that completed: did the tuning give a usable, better controller?

A run that finishes (status ok) may still have a bad result, and says so: ``summary.json`` gets
``verdict`` and ``reasons``, the console a WARNING line, the MLflow run a tag, a sweep's table a
column. The verdicts, worst first:

* ``unstable``: the tuned loop is unstable (closed-loop poles of the linear model, or a data-based
  prediction of an unstable loop);
* ``suspect``: the figures cannot be trusted: the output hardly moved (a dead zone never left),
  the actuator saturated most of the time, the optimiser never left its start point, no candidate
  met the method's constraints, the method's own prediction missed the validated loop, or nothing
  at all checks a controller tuned from recorded data;
* ``no_better``: the tuned loop is not better than the initial one (J ≥ J0, or for a method
  without a reference model a settling time no shorter);
* ``improved``: none of the above.

Exit code 0 stays for every completed run; ``fail_on`` (or ``strict=true``) turns chosen verdicts
into exit 1 for scripted use (:attr:`pipeline.config.schema.Settings.failing`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from methods.core.results import TuningResult
from pipeline.config.schema import VERDICTS

#: Worst first.
RANK = {"unstable": 3, "suspect": 2, "no_better": 1, "improved": 0}


@dataclass(frozen=True)
class Verdict:
    """One word and the reasons for it."""

    verdict: str
    reasons: tuple[str, ...] = ()

    @property
    def bad(self) -> bool:
        return self.verdict != "improved"


def judge(metrics: Mapping[str, float], result: TuningResult | None, loop: Any, data: Any,
          input_range: tuple[float, float] | None, theta0: np.ndarray | None, method_name: str) -> Verdict:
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
    """
    found: dict[str, list[str]] = {v: [] for v in VERDICTS}
    m = metrics
    if m.get("closed_loop_stable") == 0.0:
        found["unstable"].append(f"the tuned loop is unstable (closed-loop pole radius "
                                 f"{m.get('closed_loop_pole_radius', float('nan')):.6f})")
    if m.get("predicted_stable") == 0.0 and loop is None:  # (a simulator's run outranks the prediction)
        found["unstable"].append("predicted unstable from the data" + "".join(
            f" ({k.replace('predicted_', '')} = {m[k]:.3g})" for k in ("predicted_gain_margin_db",
                                                                       "predicted_phase_margin_deg")
            if k in m and m[k] < 0))
    elif loop is None and "predicted_overshoot_pct" in m:
        found["improved"].append(prediction_line(m))
    _movement(found, data, loop)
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
        step = float(np.ptp(data.r)) or 1.0
        if m["virtual_error_max"] > 0.02 * step:
            found["suspect"].append("the method's prediction misses the validated loop by "
                                    f"{m['virtual_error_max']:.3g} "
                                    f"(more than the 2 % band of the step)")
    if loop is None and not any(k.startswith("predicted_") for k in m):
        found["suspect"].append("recorded data: no data-based prediction of the tuned loop (validate.predictor=none, "
                                "or the data cannot tell), so nothing checks it before it is switched on")
    _comparison(found, m, method_name, recorded=loop is None)
    worst = max((v for v in VERDICTS if found[v]), key=RANK.get, default="improved")
    reasons = tuple(r for v in sorted(VERDICTS, key=RANK.get, reverse=True) for r in found[v])
    return Verdict(worst, reasons)


def prediction_line(m: Mapping[str, float]) -> str:
    """"predicted overshoot 31 % ± 6 %, settling 2.1 s ± 0.2 s, ..." from a run's metrics."""
    parts = []
    for key, label, unit in (("overshoot_pct", "overshoot", "%"), ("settling_time_s", "settling", "s"),
                             ("gain_margin_db", "GM", "dB"), ("phase_margin_deg", "PM", "deg")):
        if f"predicted_{key}" in m:
            band = m.get(f"predicted_{key}_band")
            parts.append(f"{label} {m[f'predicted_{key}']:.3g} {unit}" + (f" ± {band:.2g} {unit}" if band else ""))
    return "predicted " + ", ".join(parts)


def _movement(found: dict, data: Any, loop: Any) -> None:
    """The output hardly moves: the plant never left its dead zone, or the data carries no information."""
    for what, y, r in (("initial experiment", None if data is None else data.y, None if data is None else data.r),
                       ("validation run", None if loop is None else loop.y, None if loop is None else loop.r)):
        if y is None or not np.all(np.isfinite(y)):
            continue
        ref = float(np.ptp(r)) if r is not None else 0.0
        if ref > 0 and float(np.ptp(y)) < 0.05 * ref:
            found["suspect"].append(f"the output hardly moves in the {what} (range {np.ptp(y):.3g} against the "
                                    f"reference's {ref:.3g}): the plant may never have left its dead zone")


def _search(found: dict, result: TuningResult, theta0: np.ndarray | None) -> None:
    """The optimiser stopped at its first point."""
    h = np.asarray(result.history, dtype=float)
    if h.size > 2 and np.all(h == h[0]) and theta0 is not None and theta0.size == result.controller_theta.size \
            and np.allclose(result.controller_theta, theta0):
        found["suspect"].append(f"the optimiser never left its start point (best cost {h[0]:.4g} from the first "
                                "iteration): the data may not constrain the parameters")


def _comparison(found: dict, m: Mapping[str, float], method_name: str, recorded: bool) -> None:
    """Better than the initial controller, by the method's own reference: J, else the step figures."""
    j = m.get("predicted_J" if recorded else "J")
    if j is not None and "J0" in m:
        if j >= m["J0"]:
            tag = "predicted J" if recorded else "J"
            found["no_better"].append(f"{tag} = {j:.4g} is not below the initial controller's J0 = {m['J0']:.4g}")
        return
    pre = "predicted_" if recorded else ""
    ts, ts0 = m.get(f"{pre}settling_time_s"), m.get("initial_settling_time_s")
    if ts is not None and ts0 is not None and ts >= ts0:
        found["no_better"].append(f"settling time {ts:.3g} s is not below the initial controller's {ts0:.3g} s")

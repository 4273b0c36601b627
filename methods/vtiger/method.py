"""V-Tiger tuning (section 2.2 of the V-Tiger paper): minimise the virtual 2 % settling time of the
closed loop computed from one step experiment, under overshoot and gain/phase-margin constraints.

For each candidate θ, the virtual response of :mod:`methods.vtiger.virtual_model` (eqs 7–9) gives
the overshoot and settling time; the margins come from G(jω) = y₀(jω)/u₀(jω) at the excited bins
and K(jω); K⁻¹ must be stable (A4). The data must start at rest and end in steady state (A6). A
candidate whose loop has not settled within the half period of the periodic extension is refused
(``rest_tolerance``; see :mod:`methods.vtiger.virtual_model`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from methods.base import OfflineMethod
from methods.core import checks
from methods.core.bounds import Bounds, interval
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError, DataError
from methods.core.problem import PENALTY, Problem
from methods.core.results import TuningResult
from methods.predict.virtual import response_prediction
from methods.vtiger.virtual_model import StepOptions, VirtualModel

log = logging.getLogger(__name__)

__all__ = ["VTiger"]


class VTiger(OfflineMethod):
    """V-Tiger tuning (section 2.2): minimise the virtual 2 % settling time under constraints.

    Parameters
    ----------
    max_overshoot_pct, min_gain_margin_db, min_phase_margin_deg : float
        The constraints (paper: 3 %, 3 dB, 20°).
    min_zero_decay, hold, open_loop_unstable_poles, require_steady_state, length_s, rest_tolerance,
    steady_window_s, max_frf_error
        How the step data is read and the virtual loop judged: the
        :class:`~methods.vtiger.virtual_model.StepOptions` (``self.step``).
    bounds : mapping, optional
        ``{lb, ub}``; None: ``search_range`` × the initial gains (paper: 0 … 2× ZN).
    search_range : [lo, hi]
        Multiples of the initial gains spanned when ``bounds`` is None.
    """

    name = "vtiger"
    requires_step = True
    criterion = "virtual settling time [s] (data length x 1-3: constraints not met)"

    def __init__(self, max_overshoot_pct: float = 3.0, min_gain_margin_db: float = 3.0,
                 min_phase_margin_deg: float = 20.0, min_zero_decay: float = 0.001, hold: int = 0,
                 open_loop_unstable_poles: int = 0, bounds: Mapping[str, Any] | None = None,
                 search_range: Any = (0.0, 2.0), require_steady_state: bool = False, length_s: float | None = None,
                 rest_tolerance: float = 1e-3, steady_window_s: float | None = None,
                 max_frf_error: float | None = None):
        self.max_overshoot_pct = checks.nonnegative(max_overshoot_pct, "max_overshoot_pct")
        self.min_gain_margin_db = checks.nonnegative(min_gain_margin_db, "min_gain_margin_db")
        self.min_phase_margin_deg = checks.number(min_phase_margin_deg, "min_phase_margin_deg", 0, 180)
        self.step = StepOptions(hold=hold, length_s=length_s, steady_window_s=steady_window_s,
                                max_frf_error=max_frf_error, require_steady_state=require_steady_state,
                                rest_tolerance=rest_tolerance, min_zero_decay=min_zero_decay,
                                open_loop_unstable_poles=open_loop_unstable_poles)
        self.bounds = bounds
        self.search_range = search_range

    def evaluate(self, model: VirtualModel, theta: np.ndarray, want_u: bool = False,
                 precise: bool = False) -> dict[str, np.ndarray]:
        """The virtual figures of every row of ``theta`` (:meth:`VirtualModel.evaluate` under this
        method's margin constraints)."""
        return model.evaluate(theta, want_u=want_u, precise=precise, min_gain_margin_db=self.min_gain_margin_db,
                              min_phase_margin_deg=self.min_phase_margin_deg)

    def horizon(self, model: VirtualModel) -> float:
        """Length of the step data in seconds: the scale of the cost's tiers."""
        return model.step.u00.size * model.ts

    def batch_cost(self, model: VirtualModel):
        """The settling time of feasible candidates, and tiers of penalties for the others."""
        horizon = self.horizon(model)

        def cost(theta: np.ndarray) -> np.ndarray:
            ev = self.evaluate(model, theta)
            timed = ev["timed"]
            v_margin = (np.maximum(self.min_gain_margin_db - ev["gain_margin_db"], 0.0)
                        / max(self.min_gain_margin_db, 1e-9)
                        + np.maximum(self.min_phase_margin_deg - ev["phase_margin_deg"], 0.0)
                        / max(self.min_phase_margin_deg, 1e-9))
            v_over = np.maximum(np.where(timed, ev["overshoot_pct"], 0.0) - self.max_overshoot_pct, 0.0) \
                / max(self.max_overshoot_pct, 1e-9)
            squash = lambda v: v / (1.0 + v)
            # Tiers, each worse than the one before: feasible (the settling time, < horizon); margins
            # met but overshoot too high (horizon · [1, 2)); margins not met (horizon · [2, 3), no
            # time response computed); not settled within the half period, the virtual response
            # being no step response then (≥ 10 horizon).
            c = np.where(timed, np.minimum(ev["settling_time_s"], horizon), horizon)
            c = np.where(timed & (v_over > 0), horizon * (1.0 + squash(v_over)), c)
            c = np.where(~timed, horizon * (2.0 + squash(v_margin)), c)
            c = np.where(ev["wrap"] > 1, horizon * (10 + np.log10(np.maximum(ev["wrap"], 1.0))), c)
            return np.where(ev["ok"] & np.isfinite(c), c, PENALTY)

        return cost

    def resolve_bounds(self, controller: LinearController, theta0: np.ndarray) -> Bounds:
        if self.bounds is not None:
            return Bounds.from_config(self.bounds, controller.names, key="method.bounds")
        if controller.bounds is not None:
            return controller.bounds
        if not np.any(theta0):
            raise ConfigError("method.bounds", "the search range is a multiple of the initial gains "
                                               "(method.search_range), which are unknown or zero: give method.bounds")
        lo, hi = interval(self.search_range, "method.search_range", "[lo, hi] multiples of the initial gains")
        a, b = lo * np.asarray(theta0, dtype=float), hi * np.asarray(theta0, dtype=float)
        return Bounds(np.minimum(a, b), np.maximum(a, b))

    # the method's contract ------------------------------------------------------------------------
    def problem(self, data, controller, theta0) -> Problem:
        theta0 = np.asarray(theta0, dtype=float)
        bounds = self.resolve_bounds(controller, theta0)
        model = self.step.prepare(data, controller)
        known = bool(np.any(theta0))  # the controller that took the data (unknown for some recorded data)
        init = self.evaluate(model, theta0, precise=True) if known else None
        if known and not init["a4"][0]:
            raise ConfigError("acquire.initial_params", "the initial controller's inverse K^-1 is unstable (a zero "
                                                        "of K outside the allowed region, assumption A4)")
        if not known:  # start the search in the middle of the box
            theta0 = 0.5 * (bounds.lb + bounds.ub)
        return Problem(self.name, controller.names, theta0, bounds=bounds, cost=self.batch_cost(model),
                       controller=controller, context=(model, init, data.meta.get("source", "data")))

    def result(self, problem, solution) -> TuningResult:
        model, init, source = problem.context
        step = model.step
        if solution.cost >= PENALTY:
            raise DataError("method", "no candidate satisfied A4 (stable K^-1) or gave a finite response")
        horizon = self.horizon(model)
        theta = np.asarray(solution.x, dtype=float)
        best = self.evaluate(model, theta, want_u=True, precise=True)
        if solution.cost >= 10 * horizon or best["wrap"][0] > 1:
            # (the best may be a candidate refused on its margins: its wrap-around shows here)
            length = (step.u00.size - (step.pad if step.k_step == 0 else 0)) * model.ts
            segment = next((w for w in step.warnings if "r has" in w), "")
            why = (f"the step segment V-Tiger used is {length:g} s long, where r changes again ({segment})" if segment
                   else f"the step data is {length:g} s long")
            raise DataError(source, "no candidate's loop settles within the half period of the periodic extension: "
                                    f"{why}, too short for V-Tiger (record longer steps, or raise method.hold)")
        notes = list(step.warnings)
        if solution.cost >= horizon:
            notes.append("no candidate met every constraint: the tuned controller is the least infeasible one "
                         "(see the virtual_* metrics)")
            log.warning("%s", notes[-1])
        metrics = {"virtual_overshoot_pct": float(best["overshoot_pct"][0]),
                   "virtual_settling_time_s": float(best["settling_time_s"][0]),
                   "virtual_gain_margin_db": float(best["gain_margin_db"][0]),
                   "virtual_phase_margin_deg": float(best["phase_margin_deg"][0]),
                   **({"initial_virtual_overshoot_pct": float(init["overshoot_pct"][0]),
                       "initial_virtual_settling_time_s": float(init["settling_time_s"][0])} if init else {}),
                   **({"virtual_band_hz": model.precise.band_hz} if model.precise.band_hz else {}),
                   "feasible": float(solution.cost < horizon),
                   "n_evals": float(solution.n_evals)}
        return self.tuned(problem, solution, metrics=metrics, notes=notes,
                          prediction=response_prediction(model, best))

    def predict(self, data, result, predictor="auto", seed=None, theta0=None, target=None):
        """As :meth:`Method.predict`, the virtual response with this run's data options."""
        from methods.predict import predict_loop

        return predict_loop(data, result, predictor, seed, theta0, step=self.step, target=target)

"""The step experiment as V-Tiger reads it (section 2.1 of the V-Tiger paper): the step segment of
the data relative to its rest (eqs 2–3), and the virtual closed loop of any candidate controller
computed from it (eqs 7–9), in the optimiser's single precision and the report's double precision.

:class:`StepOptions` holds how the data is read (the method's ``hold``, ``length_s``,
``steady_window_s``, ``max_frf_error``, ...); :meth:`StepOptions.prepare` gives the
:class:`VirtualModel` of one experiment and controller class, whose :meth:`VirtualModel.evaluate`
gives the virtual figures of a population of candidates. Both the tuning method
(:mod:`methods.vtiger.method`) and the prediction of any method's tuned loop
(:mod:`methods.predict.virtual`) use them.

The periodic extension assumes that one half period holds the whole transient of the *evaluated*
loop too: a slow mode of a candidate loop (an integrating plant, a small integral gain) wraps
around into the next half period and biases the virtual response near the 2 % band. Such
candidates are flagged (``rest_tolerance``). ``hold`` continues the step data's settling tail
``hold`` times its length before the extension, which lengthens the period without new data.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from methods.core import checks
from methods.core.analysis import frequency_margins, nyquist_encirclements, zeros_inside
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.step import steady_state_problems, step_figures, step_segment
from methods.vtiger.extension import frf_relative_error, steady_levels, window_drift
from methods.vtiger.virtual_loop import VirtualLoop

log = logging.getLogger(__name__)

__all__ = ["StepData", "StepOptions", "VirtualModel"]


@dataclass(frozen=True, eq=False)
class StepData:
    """The step segment of an experiment as eqs (2)–(3) need it.

    Attributes
    ----------
    u00, y00, r00 : ndarray
        Input, output and reference relative to the rest before the step (with ``pad`` samples of
        rest in front when the step is at the first sample).
    t : ndarray
        Time from the step.
    pad : int
        Samples of rest put in front of the data.
    k_step : int
        Sample of the step in the data.
    rest : (float, float, float)
        The rest levels of u, y and r before the step (the data's scale).
    levels : dict or None
        Steady levels of u and y that anchor the extension (``steady_window_s``).
    frf_error : ndarray or None
        Relative error of G per bin from repeated runs (``max_frf_error``).
    rest_window : int
        Samples averaged at the end of the period by the wrap-around check.
    warnings : tuple of str
        Problems with assumption A6 (and which step of the record was used).
    offset : int
        Sample of the record where the step segment (with its rest) begins.
    """

    u00: np.ndarray
    y00: np.ndarray
    r00: np.ndarray
    t: np.ndarray
    pad: int
    k_step: int
    rest: tuple[float, float, float]
    levels: Mapping[str, tuple[float, float]] | None
    frf_error: np.ndarray | None
    rest_window: int
    warnings: tuple[str, ...]
    offset: int = 0

    @property
    def start(self) -> int:
        """First sample of the step response in u00, y00."""
        return max(self.k_step, self.pad)


@dataclass(frozen=True)
class StepOptions:
    """How V-Tiger reads a step experiment (the data options of :class:`~methods.vtiger.method.VTiger`).

    Parameters
    ----------
    hold : int
        Periodic-extension lengthening (see the module doc); 0 is the paper's plain extension.
    length_s : float, optional
        Use only the first ``length_s`` seconds of the step data (the paper's Fig. 5 varies it).
    steady_window_s : float, optional
        Noisy data: anchor the periodic extension on the mean of the last ``steady_window_s``
        seconds (which must be steady, A6) and on the mean of the rest before the step, instead
        of eq (3)'s single samples x₀₀(N/2) and x₀₀(1). None: eq (3) as printed. The wrap-around
        check then averages as many samples at the end of the period.
    max_frf_error : float, optional
        Repeated experiments: judge the margins only on the band where the relative standard error
        of G(jω) = y₀/u₀, estimated from the runs (:func:`~methods.vtiger.extension.frf_relative_error`),
        stays below this. None: every excited bin (the paper).
    require_steady_state : bool
        Refuse data whose ends are not steady (A6) instead of warning.
    rest_tolerance : float
        A candidate's virtual response must be back within this fraction of the step of rest at
        the end of the period; otherwise its loop has not settled within the half period, its tail
        wraps around, and its virtual response is not its step response.
    min_zero_decay : float
        K⁻¹ must be stable with margin: every zero of K(θ) has |z| ≤ exp(−min_zero_decay·t_s), the
        discrete image of "real part at most −0.001 rad/s" (A4).
    open_loop_unstable_poles : int
        Number of unstable poles of G, for the Nyquist criterion (0: stability from the margins).
    """

    hold: int = 0
    length_s: float | None = None
    steady_window_s: float | None = None
    max_frf_error: float | None = None
    require_steady_state: bool = False
    rest_tolerance: float = 1e-3
    min_zero_decay: float = 0.001
    open_loop_unstable_poles: int = 0

    def __post_init__(self) -> None:
        values = {"hold": checks.whole(self.hold, "hold", 0),
                  "length_s": checks.optional(checks.positive, self.length_s, "length_s", unit="seconds"),
                  "steady_window_s": checks.optional(checks.positive, self.steady_window_s, "steady_window_s",
                                                     unit="seconds"),
                  "max_frf_error": checks.optional(checks.positive, self.max_frf_error, "max_frf_error"),
                  "require_steady_state": checks.boolean(self.require_steady_state, "require_steady_state"),
                  "rest_tolerance": checks.positive(self.rest_tolerance, "rest_tolerance"),
                  "min_zero_decay": checks.nonnegative(self.min_zero_decay, "min_zero_decay"),
                  "open_loop_unstable_poles": checks.whole(self.open_loop_unstable_poles, "open_loop_unstable_poles",
                                                           0)}
        for key, value in values.items():
            object.__setattr__(self, key, value)

    def step_data(self, data: Experiment, warn: bool = True) -> StepData:
        """u₀₀, y₀₀, r₀₀ relative to the rest before the step, the time from the step, and the A6 check.

        Eqs (2)–(3) mirror the data about the mean of its first and last values, so the first value
        must be the rest before the step. When the step is at the first sample (a simulation from
        rest), one sample of the rest (zeros) is put in front of the data. ``warn``: the problems
        are logged as warnings (V-Tiger's own data); else they are only kept in ``warnings`` (a
        prediction of another method's loop, which says them in its notes).
        """
        src = data.meta.get("source", "data")
        n = data.n if self.length_s is None else min(data.n, int(round(self.length_s / data.ts)))
        if n < 8:
            raise ConfigError("method.length_s", f"{self.length_s} s leaves {n} samples: too few")
        lo, hi, chosen = step_segment(np.asarray(data.r[:n], dtype=float), np.asarray(data.average()[1][:n], float),
                                      data.ts, src)
        r = np.asarray(data.r[lo:hi], dtype=float)
        u_data, y_data = np.asarray(data.u[lo:hi], dtype=float), np.asarray(data.y[lo:hi], dtype=float)
        changed = np.flatnonzero(np.abs(r - r[0]) > 1e-12 * max(1.0, np.abs(r).max()))
        if changed.size == 0 and not np.any(r):
            raise DataError(src, "V-Tiger needs step-response data: r is zero")
        k_step = int(changed[0]) if changed.size else 0
        if k_step == 0:
            pad, rest = 1, (0.0, 0.0, 0.0)
        else:
            # the rest before the step: its mean (its first sample on noise-free data)
            pad, rest = 0, (float(np.mean(u_data[:k_step])), float(np.mean(y_data[:k_step])), float(r[0]))
        u00, y00, r00 = (np.concatenate([np.zeros(pad), x - x0])
                         for x, x0 in zip((u_data, y_data, r), rest, strict=True))
        problems: list[str] = []
        levels, window = None, 1
        if self.steady_window_s is not None:
            window = max(1, int(round(self.steady_window_s / data.ts)))
            if window > u00.size - max(k_step, pad):
                raise ConfigError("method.steady_window_s", f"{self.steady_window_s} s is longer than the data "
                                                            "after the step")
            levels = {key: steady_levels(x, max(k_step, pad), window) for key, x in (("u", u00), ("y", y00))}
            problems += [f"method.steady_window_s: {p}" for p in window_drift(y00, window, "y00")]
        frf_error = None
        if self.max_frf_error is not None and data.u_runs is not None and data.y_runs is not None \
                and data.u_runs.shape[0] > 1:
            frf_error = frf_relative_error(data.u_runs[:, lo:hi], data.y_runs[:, lo:hi], k_step,
                                           window if levels else None, pad, self.hold)
        elif self.max_frf_error is not None:
            log.warning("method.max_frf_error needs repeated runs (acquire.repeats > 1) to estimate the error of G: "
                        "margins are judged on every excited bin")
        for name, x in (("u00", u00), ("y00", y00)):
            span = float(np.ptp(x)) or 1.0
            pre = x[:k_step]
            if k_step > 3 and abs(np.mean(pre[k_step // 2:]) - np.mean(pre[: k_step // 2])) > 0.01 * span:
                problems.append(f"{name} is not at rest before the step (assumption A6)")
            problems += [p for p in steady_state_problems(x, name) if "its end" in p]
        if chosen:
            problems.insert(0, chosen)
        if problems and self.require_steady_state and not (chosen and len(problems) == 1):
            raise DataError(src, problems[1 if chosen else 0])
        for p in problems:
            log.log(logging.WARNING if warn else logging.DEBUG, "%s", p)
        t = (np.arange(u00.size) - (pad if k_step == 0 else k_step)) * data.ts
        return StepData(u00=u00, y00=y00, r00=r00, t=t, pad=pad, k_step=k_step, rest=rest, levels=levels,
                        frf_error=frf_error, rest_window=window, warnings=tuple(problems), offset=lo)

    def prepare(self, data: Experiment, controller: LinearController, warn: bool = True,
                optimiser: bool = True) -> VirtualModel:
        """The step data of ``data`` prepared for candidates of ``controller`` (``warn``: see
        :meth:`step_data`; ``optimiser=False``: only the reported figures' double-precision loop is
        built, and the optimiser's evaluations use it too)."""
        step = self.step_data(data, warn)

        def loop(single: bool) -> VirtualLoop:
            return VirtualLoop(step.u00, step.y00, step.r00, controller, data.ts, self.hold, single=single,
                               levels=step.levels, frf_error=step.frf_error, max_frf_error=self.max_frf_error,
                               rest_window=step.rest_window)

        precise = loop(False)
        return VirtualModel(step, controller, data.ts, fast=loop(True) if optimiser else precise, precise=precise,
                            options=self)


@dataclass(frozen=True, eq=False)
class VirtualModel:
    """The step data of one experiment prepared for one controller class: the optimiser's
    single-precision loop and the double-precision loop of the reported figures."""

    step: StepData
    controller: LinearController
    ts: float
    fast: VirtualLoop
    precise: VirtualLoop
    options: StepOptions

    def evaluate(self, theta: np.ndarray, want_u: bool = False, precise: bool = False,
                 min_gain_margin_db: float = -np.inf, min_phase_margin_deg: float = -np.inf) -> dict[str, np.ndarray]:
        """Virtual figures of every row of ``theta``: overshoot, settling, margins, feasibility.

        ``precise`` evaluates in double precision (the reported figures); the optimiser's calls
        use single precision and compute no time response for the candidates whose margins fall
        short of ``min_gain_margin_db`` and ``min_phase_margin_deg`` (their figures are NaN).
        """
        options, step, controller = self.options, self.step, self.controller
        loop_model = self.precise if precise else self.fast
        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        start = step.start
        nyquist = bool(options.open_loop_unstable_poles)
        # the frequency-domain checks first: they need K at a few hundred bins only
        full = loop_model.loop(theta, full=nyquist)
        loop = full[:, np.searchsorted(loop_model.exc_all, loop_model.exc)] if nyquist else full  # margins' grid
        gm, pm = frequency_margins(loop, loop_model.omega)
        if loop_model.band_hz is not None and loop.shape[1]:
            # Beyond the band the data cannot tell G: a loop still above unit gain at the band's edge
            # has its gain crossover out of sight (its phase margin is unknown: counted as -180 deg),
            # and a loop whose phase has not crossed -180 deg within the band is credited with the
            # gain margin it has at the edge, -20 log10 |L|, not with an infinite one.
            edge = np.abs(loop[:, -1])
            with np.errstate(divide="ignore"):
                pm = np.where(np.isinf(pm) & (edge >= 1.0), -180.0, pm)
                gm = np.where(np.isinf(gm), -20 * np.log10(edge), gm)
        stable_inv = zeros_inside(controller.numerators(theta), np.exp(-options.min_zero_decay * self.ts))
        stable = np.ones(p, dtype=bool)
        if nyquist:  # the encirclements on every bin
            closed = np.concatenate([full, np.conj(full[:, ::-1])], axis=1)
            stable = nyquist_encirclements(closed) == options.open_loop_unstable_poles
        nan = np.full(p, np.nan)
        if precise or want_u:
            y, u = loop_model.response(theta, want_u=want_u)
            figs = step_figures(step.t[start:], y[:, start:], rise=precise, final=loop_model.steady(theta))
            finite, residual, timed = np.all(np.isfinite(y), axis=1), loop_model.last_residual, np.ones(p, dtype=bool)
        else:
            # The optimiser's path. As the paper argues, the time response of a loop without its
            # stability margins says nothing about the true one: candidates that fail A4, the
            # margins or the Nyquist count are not given one (their figures are NaN), which saves
            # a third of the work in a typical swarm. The others are done block by block.
            y = u = None
            timed = stable_inv & stable & (gm >= min_gain_margin_db) & (pm >= min_phase_margin_deg)
            figs = {"overshoot_pct": nan.copy(), "settling_time_s": nan.copy(), "rise_time_s": nan}
            finite, residual = np.ones(p, dtype=bool), np.zeros(p)
            if timed.any():
                part = loop_model.figures(theta[timed], step.t[start:], start)
                for key in ("overshoot_pct", "settling_time_s"):
                    figs[key][timed] = part[key]
                finite[timed], residual[timed] = part["finite"], part["last_residual"]
        # A candidate whose loop has not settled within the half period wraps its tail around the
        # periodic extension; its virtual response is then not its step response: refuse it.
        step_size = max(float(np.abs(step.r00[-1])), 1e-300)
        wrap = residual / (options.rest_tolerance * step_size)
        return {"y": y, "u": u, "overshoot_pct": figs["overshoot_pct"], "settling_time_s": figs["settling_time_s"],
                "rise_time_s": figs["rise_time_s"], "gain_margin_db": gm, "phase_margin_deg": pm,
                "ok": stable_inv & stable & finite, "a4": stable_inv, "wrap": wrap, "timed": timed}

"""The prediction of a tuned 1-DOF loop from data with a periodic reference (square waves, sinusoids,
repeated PRBS): the periodic virtual response, period by period.

In periodic steady state the DFT of one period gives u₀(jω), y₀(jω) and r(jω) at the period's
harmonics exactly, so eqs (7)–(9) of the V-Tiger paper give the tuned loop's response to the same
periodic reference without any extension: r₁ = K⁻¹u₀ + y₀, y = (r/r₁) y₀, u = (r/r₁) u₀. Each period
after the first (which starts from rest) gives one; their mean is the prediction and their spread
the band (fewer than three steady periods: replicas of one with the data's noise again, about the
mean, over √2). The step figures are
read on the largest edge of r in the period, up to the next one; the margins come from
G = y₀/u₀ at the excited harmonics that the noise leaves accurate (``MAX_RELATIVE_ERROR``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from methods.core.analysis import has_integrator
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.core.step import period_of
from methods.predict.common import (
    bands_from,
    low_frequency_sign,
    margins_of,
    settling_band,
    step_figures_of,
    widen,
    widened,
    window_cost,
)
from methods.predict.virtual import SAMPLES, noise_level
from methods.vtiger.virtual_loop import controller_response

__all__ = ["MAX_RELATIVE_ERROR", "period_of", "periodic_prediction", "unit_step"]

#: A harmonic whose estimate of G is less accurate than this (relative) counts as unknown.
MAX_RELATIVE_ERROR = 0.1
#: Steady periods needed for their spread to be the band (fewer: noise replicas of one of them).
MIN_SPREAD = 3


def periodic_prediction(data: Experiment, result: TuningResult, period: int, seed: Any = None,
                        theta0: np.ndarray | None = None, target: np.ndarray | None = None) -> Prediction:
    """The periodic virtual response of ``result``'s controller (see the module doc).

    ``target`` (M r on the data's scale) adds the predicted J of the tuned loop over the periods
    used, and with the initial controller ``theta0`` of closed-loop data J0's prediction over the
    same periods (the initial loop's own virtual response: the data's periodic mean)."""
    u, y = data.average()
    count = data.n // period
    use = list(range(1, count)) if count > 1 else [0]  # (the first period starts from rest)
    bins = np.fft.rfftfreq(period, data.ts) * 2 * np.pi
    num, den = _controller(result, period)
    kc = result.controller.tf(result.controller_theta)
    per = [_one(u[p * period:(p + 1) * period], y[p * period:(p + 1) * period], data.r[:period], num, den)
           for p in use]
    yv, uv = np.mean([q[0] for q in per], axis=0), np.mean([q[1] for q in per], axis=0)
    g = np.mean([q[2] for q in per], axis=0)
    sigma = noise_level(y)
    # where the data knows G: the excited harmonics whose relative error from the output noise,
    # √P σ / |Y| per period averaged over the periods used, is at most MAX_RELATIVE_ERROR
    y_mean = np.fft.rfft(np.mean([y[p * period:(p + 1) * period] for p in use], axis=0))
    with np.errstate(divide="ignore"):
        rel = np.sqrt(period / len(use)) * sigma / np.abs(y_mean)
    exc = per[0][3] & (rel <= MAX_RELATIVE_ERROR)
    t = np.arange(period) * data.ts

    def cost(y_period: np.ndarray) -> dict[str, float]:  # J over the periods used
        j = window_cost(np.tile(y_period, len(use)), target, use[0] * period)
        return {} if j is None else {"J": j}

    point = _figures(t, yv, uv, data.r[:period], g, kc, bins, exc)
    point[0].update(cost(yv))
    samples, factor, how = [], 1.0, ""
    if len(per) >= MIN_SPREAD:
        samples = [_figures(t, q[0], q[1], data.r[:period], q[2], kc, bins, exc) for q in per]
        for sample, q in zip(samples, per, strict=True):
            sample[0].update(cost(q[0]))
        factor, how = 1 / np.sqrt(len(per)), f"the spread over {len(per)} periods, over √{len(per)}"
    elif sigma > 0:  # (too few periods for a spread: replicas of the first one used, about the mean)
        rng = np.random.default_rng(seed)
        k = use[0] * period
        c0 = result.controller.tf(theta0) if theta0 is not None and data.meta.get("loop") == "closed" else None
        own = _figures(t, per[0][0], per[0][1], data.r[:period], per[0][2], kc, bins, exc)[0]
        own.update(cost(per[0][0]))
        for _ in range(SAMPLES):
            n = sigma * rng.standard_normal(period)
            du = c0.filter(n) if c0 is not None else 0.0
            q = _one(u[k:k + period] - du, y[k:k + period] + n, data.r[:period], num, den)
            replica = _figures(t, q[0], q[1], data.r[:period], q[2], kc, bins, exc)
            replica[0].update(cost(q[0]))
            shifted = {key: v - own[key] + point[0][key] for key, v in replica[0].items()
                       if key in own and key in point[0]}
            samples.append((shifted, *replica[1:]))
        factor, how = 1 / np.sqrt(2), (f"{SAMPLES} replicas of a period with the data's noise again, about the "
                                      f"mean of {len(per)}, over √2")
    figures, unknown, spread = point
    figures["low_frequency_sign"] = low_frequency_sign(g[exc], bins[exc], kc)
    if theta0 is not None and data.meta.get("loop") == "closed" and "J" in figures:
        num0, den0 = controller_response(result.controller, np.asarray(theta0, dtype=float)[None, :], period)
        y0 = np.mean([_one(u[p * period:(p + 1) * period], y[p * period:(p + 1) * period], data.r[:period],
                           num0[0], den0)[0] for p in use], axis=0)
        figures.update({f"{k}0": v for k, v in cost(y0).items()})
    bands = widen(bands_from([s[0] for s in samples], figures), figures, factor) if samples else \
        {k: (v, v) for k, v in figures.items()}
    step_y, step_u = unit_step(yv, uv, data.r[:period])
    size = float(np.ptp(data.r[:period])) or 1.0
    drift = _transient(y, period, sigma) / size
    # the previous edge's response has not quite died out at this edge: d(H) = the unit-step
    # response's distance from its final value at the half period, in the level before the edge
    # and in the response after it (twice)
    final = 1.0 if has_integrator(kc) else float(step_y[-1])
    tail = 2 * max(float(abs(step_y[-1] - step_y[-max(2, step_y.size // 20)])), abs(final - float(step_y[-1])))
    spread = {**spread, "overshoot_pct": 100 * (drift + tail), "settling_time_s": 2 * data.ts,
              "rise_time_s": 2 * data.ts}
    bands = widened(bands, spread)
    if "settling_time_s" in bands and drift + tail > 0:
        # a level known to ± (drift + tail) moves the 2 % band's last exit: settle at 2 % ∓ it
        bands["settling_time_s"] = settling_band(t[:step_y.size], step_y, drift + tail, bands["settling_time_s"])
    k_edge = _edge(data.r[:period])
    start = use[0] * period + k_edge
    y_out = np.roll(yv, -k_edge)
    return Prediction(figures=figures, bands=bands, unknown=tuple(unknown), step_y=step_y, step_u=step_u,
                      y=y_out[: min(period, data.n - start)], u=np.roll(uv, -k_edge)[: min(period, data.n - start)],
                      start=start, cost_window=(use[0] * period, count * period) if "J" in figures else None,
                      source="the periodic virtual response of the tuned controller, period by period "
                                          "(V-Tiger eqs 7-9 on the DFT of each steady period)",
                      notes=(f"band: {how}" if how else "band: the data is noise-free, the prediction exact",
                             "band: widened by the interpolation between harmonics, the data's remaining transient "
                             f"({100 * drift:.2g} % of the step) and the sampling",
                             f"periods: {len(per)} of {period * data.ts:g} s used"
                             + (f"; J predicted over them ({use[0] * period * data.ts:g}-"
                                f"{count * period * data.ts:g} s of the record), J0 likewise"
                                if "J" in figures else "")))


def _transient(y: np.ndarray, period: int, sigma: float) -> float:
    """How far the last period of the data is from periodic steady state: the largest change of y
    from the period before, less what the noise explains (≈ 4σ√2), on the data's scale."""
    count = y.size // period
    if count < 2:
        return 0.0
    a, b = y[(count - 2) * period:(count - 1) * period], y[(count - 1) * period:count * period]
    half = period // 2  # (compared over the second halves, after each edge has settled)
    d = float(np.max(np.abs(b[half:] - a[half:])))
    return max(0.0, d - 4 * np.sqrt(2) * sigma)


def _controller(result: TuningResult, n: int) -> tuple[np.ndarray, np.ndarray]:
    """K = B/A of the tuned controller at the rfft bins of a length-n DFT."""
    num, den = controller_response(result.controller, result.controller_theta[None, :], n)
    return num[0], den


def _one(u: np.ndarray, y: np.ndarray, r: np.ndarray, num: np.ndarray, den: np.ndarray):
    """The virtual response of one period: (y, u, G at the bins, excited bins)."""
    n = u.size
    U, Y, R = np.fft.rfft(u), np.fft.rfft(y), np.fft.rfft(r)
    with np.errstate(all="ignore"):
        r1 = den / num * U + Y  # eq (7) with K⁻¹ = A/B (0 at an integrator's DC bin)
        zero = np.abs(r1) <= 1e-12 * np.max(np.abs(r1))
        gain = np.where(zero, 0.0, R / np.where(zero, 1.0, r1))
        g = Y / U
    exc = (np.abs(R) > 1e-9 * np.abs(R).max()) & (np.abs(U) > 1e-9 * np.abs(U).max())
    exc[0] = False
    return np.fft.irfft(gain * Y, n), np.fft.irfft(gain * U, n), g, exc


def _edge(r: np.ndarray) -> int:
    """The sample of the largest jump of r within the period."""
    d = np.abs(np.diff(np.concatenate([r[-1:], r])))
    return int(np.argmax(d))


def unit_step(y: np.ndarray, u: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The response to the largest edge of r, from the edge up to the next one, per unit step and
    relative to the level before the edge (the end of the period, in periodic steady state)."""
    k = _edge(r)
    rr, yy, uu = np.roll(r, -k), np.roll(y, -k), np.roll(u, -k)
    jumps = np.flatnonzero(np.abs(np.diff(rr)) > 1e-9 * max(1.0, np.abs(rr).max()))
    end = int(jumps[0]) + 1 if jumps.size else rr.size
    size = float(rr[0] - rr[-1]) or 1.0
    return (yy[:end] - yy[-1]) / size, (uu[:end] - uu[-1]) / size


def _figures(t, y, u, r, g, k, bins, exc) -> tuple[dict[str, float], list[str], dict[str, float]]:
    """Step figures on the largest edge of r (up to the next edge) and margins at the excited bins."""
    ys, us = unit_step(y, u, r)
    figs = step_figures_of(t[:ys.size], ys, us, 1.0)
    margins, unknown, spread = margins_of(g[exc], bins[exc], np.isfinite(g[exc]), k)
    figs.update(margins)
    return figs, unknown, spread

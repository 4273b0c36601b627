"""Step-response figures and the steady-state checks of step-like data.

:func:`step_figures` is the one definition of the step figures (overshoot, undershoot, 2 % settling
time, 10–90 % rise time), python-control's ``step_info`` vectorised over a population of responses
and measured against the loop's steady state; :func:`step_info` is its form for one response.

>>> import numpy as np
>>> t = np.arange(200) * 0.05
>>> figs = step_figures(t, 1 - np.exp(-t), final=1.0)
>>> round(float(figs["settling_time_s"][0]), 2)
3.95

A response that creeps towards its steady state has not settled when it leaves the record, however
still its last samples look:

>>> creep = 1 - 0.9 * np.exp(-t) - 0.1 * np.exp(-t / 50)
>>> float(step_figures(t, creep, final=1.0)["settling_time_s"][0])
inf
"""

from __future__ import annotations

import numpy as np

__all__ = ["period_of", "steady_state_problems", "step_figures", "step_index", "step_info", "step_segment"]

#: An overshoot or undershoot below this (%) is the arithmetic's rounding, not the loop's: 0.
RESOLUTION_PCT = 1e-6


def step_figures(t: np.ndarray, y: np.ndarray, baseline: float = 0.0, threshold: float = 0.02,
                 tail: int | None = None, rise: bool = True, final: float | np.ndarray | None = None
                 ) -> dict[str, np.ndarray]:
    """Overshoot and undershoot (%), settling time (2 %) and rise time (10–90 %) of each row of ``y``,
    measured against the steady state ``final``.

    The definitions are python-control's ``step_info`` (and MATLAB's ``stepinfo``): the steady state
    is the loop's own (:func:`~methods.core.analysis.closed_loop_dc_gain` times the step: the step
    itself for a loop with integral action), given as ``final``, one number or one per row; the
    settling time is the first time after which the response stays within ``threshold`` of it. A
    response still outside the band at its last sample has not settled within the horizon: its
    settling time is ``inf`` ("longer than the horizon"), never the time of its last sample; one that
    never reaches 90 % of the steady state has an infinite rise time. ``final=None`` takes the mean
    of the last ``tail`` samples (default 2 %, at least 3): only where the steady state cannot be
    known (a nonlinear plant without integral action), and said so by the caller. ``rise=False``
    skips the rise time (NaN), which an optimiser does not need. An overshoot or undershoot below
    ``RESOLUTION_PCT`` (a response that meets its steady state to the last bits) is 0.
    """
    y = np.atleast_2d(y)
    if baseline:
        y = y - baseline
    p, n = y.shape
    tail = tail or max(3, n // 50)
    levels = y[:, -tail:].mean(axis=1) if final is None else np.broadcast_to(np.asarray(final, dtype=float), (p,))
    with np.errstate(all="ignore"):
        high, low = y.max(axis=1), y.min(axis=1)
        peak, trough = np.where(levels >= 0, high, -low), np.where(levels >= 0, low, -high)  # of sign(final)·y
        size = np.abs(levels)
        overshoot = np.where(peak > size, 100 * (peak - size) / size, 0.0)
        undershoot = np.where(trough < 0, -100 * trough / size, 0.0)
        overshoot[overshoot < RESOLUTION_PCT] = 0.0
        undershoot[undershoot < RESOLUTION_PCT] = 0.0
        dev = np.divide(y, levels[:, None])
        dev -= 1
        outside = np.abs(dev, out=dev) >= threshold
    back = np.argmax(outside[:, ::-1], axis=1)  # samples from the end to the last one outside the band
    last = np.where(outside[np.arange(p), n - 1 - back], n - 1 - back, -1)
    settled = last + 1
    settling = np.where(settled < n, t[np.minimum(settled, n - 1)], np.inf)
    if rise:
        sgn = np.sign(levels)[:, None]
        lo_hit, hi_hit = sgn * (y - 0.1 * levels[:, None]) >= 0, sgn * (y - 0.9 * levels[:, None]) >= 0
        lo, hi = np.argmax(lo_hit, axis=1), np.argmax(hi_hit, axis=1)
        rise_time = np.where(hi_hit.any(axis=1), t[hi] - t[lo], np.inf)
    else:
        rise_time = np.full(p, np.nan)
    bad = ~np.isfinite(levels) | (levels == 0)
    return {"overshoot_pct": np.where(bad, np.inf, overshoot), "undershoot_pct": np.where(bad, np.inf, undershoot),
            "settling_time_s": np.where(bad, np.inf, settling), "rise_time_s": np.where(bad, np.inf, rise_time),
            "final": np.array(levels)}


def step_info(t: np.ndarray, y: np.ndarray, start: float, baseline: float = 0.0,
              final: float | None = None) -> dict[str, float]:
    """The figures of :func:`step_figures` of one response to a step at ``start`` (relative to
    ``baseline``, against the steady state ``final`` relative to it); a figure that is not defined
    (a settling or rise longer than the horizon) is left out."""
    k0 = int(np.searchsorted(t, start - 1e-12))
    tt = t[k0:] - t[k0]
    yy = y[k0:] - baseline
    if tt.size < 3 or not np.all(np.isfinite(yy)):
        return {}
    figs = step_figures(tt, yy, final=final)
    if not np.isfinite(figs["final"][0]) or abs(figs["final"][0]) < 1e-12:
        return {}
    out = {k: float(figs[k][0]) for k in ("overshoot_pct", "undershoot_pct", "settling_time_s", "rise_time_s")}
    return {k: v for k, v in out.items() if np.isfinite(v)}


def steady_state_problems(x: np.ndarray, name: str, fraction: float = 0.05, tol: float = 0.01) -> list[str]:
    """Assumption A6 of the V-Tiger paper: the first and last ``fraction`` of ``x`` vary by less than
    ``tol`` of its range (after a short moving average, robust to measurement noise)."""
    x = np.asarray(x, dtype=float)
    span = float(np.max(x) - np.min(x))
    if span == 0:
        return []
    m = max(4, int(fraction * x.size))
    out = []
    for where, seg in (("start", x[:m]), ("end", x[-m:])):
        w = max(1, m // 8)
        smooth = np.convolve(seg, np.ones(w) / w, mode="valid")
        drift = float(np.ptp(smooth))
        if drift > tol * span:
            out.append(f"{name} is not in steady state at its {where} (varies by {100 * drift / span:.1f} % of its "
                       f"range over the {where}ing {100 * fraction:.0f} %; assumption A6)")
    return out


def step_index(r: np.ndarray) -> int | None:
    """The sample where a step-like reference leaves its rest, or None for any other reference.

    Step-like: constant, then one monotone change that settles (a step or a filtered step), or
    non-zero from the first sample (a step from rest at zero). A square wave is not.
    """
    r = np.asarray(r, dtype=float)
    tol = 1e-12 * max(1.0, np.abs(r).max())
    d = np.diff(r)
    changes = np.flatnonzero(np.abs(d) > tol)
    if changes.size == 0:
        return 0 if np.any(r) else None  # a step at the first sample, from rest at zero
    after = d[changes[0]:]
    if not (np.all(after >= -tol) or np.all(after <= tol)):
        return None  # it goes back: not one step
    if steady_state_problems(r, "r"):
        return None
    return int(changes[0] + 1)


def step_segment(r: np.ndarray, y: np.ndarray, ts: float, src: str = "data") -> tuple[int, int, str]:
    """The part of a record that holds one usable step: (first sample, end, a note of which step).

    The steps of r are its changes after a constant stretch (a filtered step is one change). A step
    is usable when the output is at rest before it (the previous step has settled) and steady at
    its end (the next change of r, or the end of the record). A record with one step is used whole.
    The first usable step is taken; none usable: the first, with the problems reported (A6).
    """
    tol = 1e-12 * max(1.0, float(np.abs(r).max()))
    moving = np.abs(np.diff(r)) > tol
    starts = [int(i) + 1 for i in np.flatnonzero(moving) if i == 0 or not moving[i - 1]]
    if r.size and abs(r[0]) > tol:
        starts = [0, *starts]  # a step at the first sample, from rest at zero
    if len(starts) <= 1:
        return 0, r.size, ""
    span = float(np.ptp(y)) or 1.0
    for j, k in enumerate(starts):
        lo = 0 if j == 0 else (starts[j - 1] + k) // 2  # the second half of the previous step's segment
        hi = starts[j + 1] if j + 1 < len(starts) else r.size
        rest = y[lo:k]
        at_rest = rest.size < 4 or abs(np.mean(rest[rest.size // 2:]) - np.mean(rest[: rest.size // 2])) <= 0.01 * span
        steady = not [p for p in steady_state_problems(y[lo:hi], "y") if "its end" in p]
        if at_rest and steady:
            return lo, hi, (f"V-Tiger used the step of r at t = {k * ts:g} s (samples {lo}–{hi - 1} of the record; "
                            f"r has {len(starts)} steps)")
    return 0, starts[1], (f"no step of r is at rest before and steady after (r has {len(starts)} steps): V-Tiger used "
                          f"the first, to t = {starts[1] * ts:g} s, where r changes again")


def period_of(r: np.ndarray, minimum: int = 8) -> int | None:
    """The period (samples) of a reference that repeats at least twice in the record, or None.

    The smallest p with r[k + p] = r[k] for every k: the squared differences D(p) = Σ (r[k + p] − r[k])²
    for all p at once from cumulative sums and one FFT autocorrelation (O(n log n)).
    """
    r = np.asarray(r, dtype=float)
    n = r.size
    if n < 2 * minimum or float(np.ptp(r)) == 0:
        return None
    scale = max(1.0, float(np.abs(r).max()))
    sq = np.concatenate([[0.0], np.cumsum(r ** 2)])
    f = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(f * np.conj(f), 2 * n)[:n]  # Σ_k r[k] r[k + p]
    p = np.arange(n)
    d = (sq[n] - sq[p]) + sq[n - p] - 2 * acf  # Σ r[k+p]² + Σ r[k]² − 2 Σ r[k] r[k+p], k < n − p
    ok = np.flatnonzero(d[minimum: n // 2 + 1] <= (1e-6 * scale) ** 2 * n) + minimum
    for q in ok:  # (confirmed exactly: the FFT's rounding is ~1e-12 of the signal's energy)
        if np.allclose(r[q:], r[:-q], rtol=0, atol=1e-9 * scale):
            return int(q)
    return None

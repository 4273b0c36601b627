"""Step-response figures and the steady-state checks of step-like data.

:func:`step_figures` is python-control's ``step_info`` (overshoot, 2 % settling time, 10–90 % rise
time) vectorised over a population of responses; :func:`step_info` is the scalar form that calls
python-control itself. Both take the final value as the mean of the last 2 % of the samples.

>>> import numpy as np
>>> t = np.arange(200) * 0.05
>>> figs = step_figures(t, 1 - np.exp(-t))
>>> round(float(figs["settling_time_s"][0]), 2)
3.95
"""

from __future__ import annotations

import numpy as np

__all__ = ["steady_state_problems", "step_figures", "step_index", "step_info", "step_segment"]


def step_figures(t: np.ndarray, y: np.ndarray, baseline: float = 0.0, threshold: float = 0.02,
                 tail: int | None = None, rise: bool = True, final: float | None = None) -> dict[str, np.ndarray]:
    """Overshoot (%), settling time (2 %) and rise time (10–90 %) of each row of ``y``.

    The definitions are python-control's ``step_info`` with the final value taken as the mean of
    the last ``tail`` samples (default 2 % of them, at least 3), as :func:`step_info` does, or
    ``final`` where it is known (a loop with integral action follows a step exactly).
    ``rise=False`` skips the rise time (NaN), which an optimiser does not need.
    """
    y = np.atleast_2d(y)
    if baseline:
        y = y - baseline
    p, n = y.shape
    tail = tail or max(3, n // 50)
    levels = y[:, -tail:].mean(axis=1) if final is None else np.full(p, float(final))
    with np.errstate(all="ignore"):
        peak = np.where(levels >= 0, y.max(axis=1), -y.min(axis=1))  # max of sign(levels)·y
        size = np.abs(levels)
        overshoot = np.where(np.abs(peak) > size, 100 * (np.abs(peak) - size) / size, 0.0)
        dev = np.divide(y, levels[:, None])
        dev -= 1
        outside = np.abs(dev, out=dev) >= threshold
    back = np.argmax(outside[:, ::-1], axis=1)  # samples from the end to the last one outside the band
    last = np.where(outside[np.arange(p), n - 1 - back], n - 1 - back, -1)
    settled = last + 1
    settling = np.where(settled < n, t[np.minimum(settled, n - 1)], np.inf)
    if rise:
        sgn = np.sign(levels)[:, None]
        lo = np.argmax(sgn * (y - 0.1 * levels[:, None]) >= 0, axis=1)
        hi = np.argmax(sgn * (y - 0.9 * levels[:, None]) >= 0, axis=1)
        rise_time = t[hi] - t[lo]
    else:
        rise_time = np.full(p, np.nan)
    bad = ~np.isfinite(levels) | (levels == 0)
    return {"overshoot_pct": np.where(bad, np.inf, overshoot), "settling_time_s": np.where(bad, np.inf, settling),
            "rise_time_s": np.where(bad, np.inf, rise_time), "final": levels}


def step_info(t: np.ndarray, y: np.ndarray, start: float, baseline: float = 0.0) -> dict[str, float]:
    """Overshoot, 2 % settling and 10–90 % rise time (python-control) of a step at ``start``."""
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

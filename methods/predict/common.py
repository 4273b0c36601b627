"""What every predictor shares: the loop figures of a predicted step response and loop frequency
response, margins that the data cannot tell reported as unknown, and bands from samples."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from methods.core.analysis import (
    characteristic_polynomial,
    closed_loop_dc_gain,
    closed_loop_radius,
    crossover_margins,
)
from methods.core.step import step_figures
from methods.core.transfer import DiscreteTF

#: The figures a prediction gives, when it can.
FIGURES = ("overshoot_pct", "settling_time_s", "rise_time_s", "u_peak", "gain_margin_db", "phase_margin_deg",
           "phase_crossover_rad_s", "gain_crossover_rad_s", "J", "J0")
#: The error a user would still call right: overshoot 3 points, GM 1 dB, PM 5 degrees; a share
#: (10 %) of the value for every other figure (settling and rise times, crossovers, the peak input, J).
TOLERANCES = {"overshoot_pct": 3.0, "gain_margin_db": 1.0, "phase_margin_deg": 5.0}
RELATIVE = 0.10


def tolerance(key: str, value: float) -> float:
    """The tolerance of a figure about ``value`` (:data:`TOLERANCES`)."""
    return TOLERANCES.get(key, RELATIVE * abs(value))


#: The figures of a loop's step response, which an unstable loop does not have.
STEP = ("overshoot_pct", "settling_time_s", "rise_time_s", "u_peak")
#: The figures of the loop's frequency response, which an unstable loop's margins are not.
MARGINS = ("gain_margin_db", "phase_margin_deg", "phase_crossover_rad_s", "gain_crossover_rad_s")


def window_cost(y: np.ndarray | None, target: np.ndarray | None, start: int = 0) -> float | None:
    """J = Σ (y − target)² over the samples of the record that ``y`` covers from ``start`` on (the
    tracking criterion of the run's reference model on the record's own reference; ``target`` is
    M r on the data's scale over the whole record). None without a target or a finite y."""
    if y is None or target is None:
        return None
    n = min(np.size(y), np.size(target) - start)
    if n <= 0:
        return None
    e = np.asarray(y, dtype=float)[:n] - np.asarray(target, dtype=float)[start:start + n]
    return float(e @ e) if np.all(np.isfinite(e)) else None


def closed_loop_output(g: DiscreteTF, k: DiscreteTF, r: np.ndarray, warm: bool) -> np.ndarray:
    """The output of the loop of plant ``g`` and controller ``k`` for the reference ``r``: from rest,
    or (``warm``) from the steady state the loop holds at r[0] (as after a warm-up)."""
    t = DiscreteTF(np.convolve(g.b, k.b), characteristic_polynomial(g, k), g.ts)
    if not warm:
        return t.filter(r)
    lead = np.full(r.size, r[0])
    return t.filter(np.concatenate([lead, r]))[r.size:]


def starts_warm(r: np.ndarray, y: np.ndarray) -> bool:
    """Whether a record begins with the loop already at its level for r[0] (a warm-up before the
    record) rather than at rest: y(0) is nearer r(0) than 0."""
    r0, y0 = float(r[0]), float(np.mean(y[: max(1, min(5, y.size))]))
    return r0 != 0 and abs(y0 - r0) < abs(y0)


def step_figures_of(t: np.ndarray, y: np.ndarray, u: np.ndarray | None, size: float,
                    final: float | None = None) -> dict[str, float]:
    """Overshoot, undershoot, settling and rise time of a step response ``y`` (from its rest at 0,
    against its steady state ``final``; None: its last samples, where the steady state is unknown)
    and the peak input per unit step."""
    figs = step_figures(t, y[None, :], final=final)
    out = {k: float(figs[k][0]) for k in ("overshoot_pct", "undershoot_pct", "settling_time_s", "rise_time_s")}
    if u is not None and size:
        out["u_peak"] = float(np.max(np.abs(u)) / abs(size))
    return {k: v for k, v in out.items() if np.isfinite(v)}


def margins_of(g: np.ndarray, omega: np.ndarray, known: np.ndarray, k: DiscreteTF, spread: bool = True
               ) -> tuple[dict[str, float], list[str], dict[str, float]]:
    """Gain and phase margins of the loop G K and their crossover frequencies, from the plant's
    frequency response ``g`` where the data knows it (``known``); a crossover outside that range
    makes its margin unknown.

    Between the known frequencies (the harmonics of a period, say) the plant is interpolated in
    polar form, log |G| and the unwrapped phase by monotone cubics (PCHIP) in log ω: a delay's
    phase and a lag's magnitude are smooth there, where the real and imaginary parts oscillate, and
    PCHIP does not overshoot between noisy points. The controller is known exactly at every
    frequency, so only G is interpolated (a PI's zero between two harmonics turns the loop's phase
    fast). The third result is the interpolation's own uncertainty per margin: how far the margins
    move with straight lines in place of the cubics (``spread=False``: not computed, empty).
    """
    from scipy.interpolate import PchipInterpolator

    if known.sum() < 3:
        return {}, ["gain_margin_db", "phase_margin_deg"], {}
    order = np.argsort(omega[known])
    w, gw = omega[known][order], g[known][order]
    logw = np.log(w)
    logmag, phase = np.log(np.abs(gw)), np.unwrap(np.angle(gw))
    dense = np.linspace(logw[0], logw[-1], max(2000, 20 * w.size))
    wd = np.exp(dense)
    kd = k.freqresp(wd)
    polar = PchipInterpolator(logw, np.column_stack([logmag, phase]))(dense)  # (both curves in one interpolant)
    out, unknown = _margins(kd * np.exp(polar[:, 0] + 1j * polar[:, 1]), wd)
    if not spread:
        return out, unknown, {}
    straight = crossover_margins(kd * np.exp(np.interp(dense, logw, logmag) + 1j * np.interp(dense, logw, phase)), wd)
    return out, unknown, {key: abs(out[key] - straight[key]) for key in ("gain_margin_db", "phase_margin_deg")
                          if key in out and key in straight}


def low_frequency_sign(g: np.ndarray, omega: np.ndarray, k: DiscreteTF) -> float:
    """The sign of the loop gain below the frequencies the data knows, integrators taken out.

    The controller's is exact (its own transfer function near ω = 0); the plant's is G(jω)(jω)^m at
    the lowest known frequency, m its integrators counted from the slope of |G| there (0 or 1).
    Negative: the feedback is positive at low frequency and the loop unstable, a slow pole outside
    the unit circle that margins read at the crossovers do not show (a PI with a negative KI)."""
    order = np.argsort(omega)
    g, omega = g[order], omega[order]
    if omega.size < 2 or not np.all(np.isfinite(g[:2])):
        return 1.0
    slope = -(np.log(np.abs(g[1])) - np.log(np.abs(g[0]))) / (np.log(omega[1]) - np.log(omega[0]))
    m = int(np.clip(np.rint(slope), 0, 1))
    plant = (g[0] * (1j * omega[0]) ** m).real
    m_k = int(np.sum(np.abs(np.roots(k.a) - 1) < 1e-9)) if k.a.size > 1 else 0
    eps = 1e-6 / k.ts
    ctrl = (k.freqresp(np.array([eps]))[0] * (1j * eps) ** m_k).real
    return 1.0 if plant * ctrl >= 0 else -1.0


def _margins(ld: np.ndarray, wd: np.ndarray) -> tuple[dict[str, float], list[str]]:
    """The margins where the data knows L (read as the truth's: python-control's), and those it
    cannot tell: a crossing below or above the known frequencies."""
    out = crossover_margins(ld, wd)
    unknown: list[str] = []
    if "phase_margin_deg" not in out:
        unknown.append("phase_margin_deg")  # |L| crosses 1 below or above the frequencies the data knows
    ph = np.unwrap(np.angle(ld))
    if "gain_margin_db" not in out and (ph[-1] > -np.pi or ph[0] < -np.pi):
        unknown.append("gain_margin_db")  # the phase may cross -180 deg where the data is silent
    return out, unknown


def bands_from(samples: list[Mapping[str, float]], point: Mapping[str, float], lo: float = 5.0,
               hi: float = 95.0) -> dict[str, tuple[float, float]]:
    """The percentile band of each figure over predictions from perturbed data (the point inside it)."""
    out = {}
    for k, v in point.items():
        vals = np.array([s[k] for s in samples if k in s and np.isfinite(s[k])])
        if vals.size >= max(3, len(samples) // 2):
            a, b = np.percentile(vals, [lo, hi])
            out[k] = (float(min(a, v)), float(max(b, v)))
    return out


def widen(bands: Mapping[str, tuple[float, float]], point: Mapping[str, float], factor: float
          ) -> dict[str, tuple[float, float]]:
    """Bands scaled about the point (e.g. by 1/√2 when the samples carry twice the data's noise)."""
    return {k: (float(point[k] - factor * (point[k] - a)), float(point[k] + factor * (b - point[k])))
            for k, (a, b) in bands.items() if k in point}


def model_figures(g: DiscreteTF, k: DiscreteTF, n: int) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """The unit-step figures (``n`` samples) and margins of the loop of a plant model ``g`` and a
    controller ``k``, and its step response y and input u. Both closed-loop maps share the
    characteristic polynomial A_G A_K + B_G B_K: T = B_G B_K / it, r → u: A_G B_K / it."""
    return models_figures([g], k, n)[0]


def models_figures(gs: Sequence[DiscreteTF], k: DiscreteTF, n: int
                   ) -> list[tuple[dict[str, float], np.ndarray, np.ndarray]]:
    """:func:`model_figures` of each plant model of ``gs`` (one sampling time) with one controller
    ``k``: K's frequency response computed once, the step figures of all the loops in one call."""
    if not gs:
        return []
    ones = np.ones(n)
    ys, us, finals = [], [], []
    for g in gs:
        char = characteristic_polynomial(g, k)
        ys.append(DiscreteTF(np.convolve(g.b, k.b), char, g.ts).filter(ones))
        us.append(DiscreteTF(np.convolve(g.a, k.b), char, g.ts).filter(ones))
        finals.append(closed_loop_dc_gain(g, k))
    figs: list[dict[str, float]] = [{} for _ in gs]
    finite = [i for i, y in enumerate(ys) if np.all(np.isfinite(y))]
    if finite:
        step = step_figures(np.arange(n) * gs[0].ts, np.array([ys[i] for i in finite]),
                            final=np.array([finals[i] for i in finite]))
        for row, i in enumerate(finite):
            out = {key: float(step[key][row]) for key in ("overshoot_pct", "undershoot_pct", "settling_time_s",
                                                           "rise_time_s")}
            out["u_peak"] = float(np.max(np.abs(us[i])))  # (per unit step)
            figs[i] = {key: v for key, v in out.items() if np.isfinite(v)}
    nyquist = np.pi / gs[0].ts
    w = np.logspace(np.log10(nyquist) - 5, np.log10(nyquist * 0.9999), 2000)
    with np.errstate(all="ignore"):
        kw = k.freqresp(w)
    for g, out in zip(gs, figs, strict=True):
        with np.errstate(all="ignore"):
            loop = g.freqresp(w) * kw
        ok = np.isfinite(loop)
        if ok.sum() > 2:
            out.update(crossover_margins(loop[ok], w[ok]))  # (python-control's stability_margins is 50x slower)
        out["closed_loop_stable"] = float(closed_loop_radius(g, k) < 1.0)
    return list(zip(figs, ys, us, strict=True))


def widened(bands: Mapping[str, tuple[float, float]], spread: Mapping[str, float]) -> dict[str, tuple[float, float]]:
    """Bands grown by a systematic uncertainty on either side (e.g. the interpolation's)."""
    return {k: (a - spread.get(k, 0.0), b + spread.get(k, 0.0)) for k, (a, b) in bands.items()}


def settling_band(t: np.ndarray, y: np.ndarray, level: float, band: tuple[float, float],
                   final: float | None = None) -> tuple[float, float]:
    """A settling band grown to the settling times at 2 % ∓ ``level`` (a level known to ± it)."""
    lo, hi = band
    for threshold in (max(0.02 - level, 0.002), 0.02 + level):
        ts = float(step_figures(t, y[None, :], threshold=threshold, rise=False, final=final)["settling_time_s"][0])
        if np.isfinite(ts):
            lo, hi = min(lo, ts), max(hi, ts)
    return lo, hi

"""The periodic extension of step data (eqs 2–3 of the V-Tiger paper) and its checks on noisy data.

From step-response data x₀₀ whose ends are in steady state (assumption A6), eqs (2)–(3) give one
period of a periodic signal (assumption A1): x₀₀ followed by its mirror about the mean of its first
and last values. On noisy data those two single samples carry their noise into the mirrored half;
:func:`steady_levels` anchors the mirror on means instead, :func:`window_drift` checks that the
window they come from is steady, and :func:`frf_relative_error` estimates how well repeated runs
determine G(jω) = y₀(jω)/u₀(jω) bin by bin.

>>> import numpy as np
>>> periodic_extension(np.array([0.0, 1.0, 3.0, 4.0])).tolist()
[0.0, 1.0, 3.0, 4.0, 4.0, 3.0, 1.0, 0.0]
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "extend",
    "frf_relative_error",
    "irfft",
    "periodic_extension",
    "rfft",
    "steady_levels",
    "tail_continuation",
    "window_drift",
]


def rfft(x, axis=-1):
    from scipy import fft

    return fft.rfft(x, axis=axis, workers=-1)


def irfft(x, n, axis=-1):
    from scipy import fft

    return fft.irfft(x, n=n, axis=axis, workers=-1)


def periodic_extension(x00: np.ndarray, start: float | None = None, end: float | None = None) -> np.ndarray:
    """Eqs (2)–(3): [x₀₀(k); −x₀₀(k) + x₀₀(1) + x₀₀(N/2)], one period of length 2·len(x₀₀).

    ``start`` and ``end`` replace x₀₀(1) and x₀₀(N/2), the levels the mirror is anchored on, by
    estimates from many samples (see :func:`steady_levels`). On noisy data the single samples
    carry their noise into the mirrored half as a constant offset, that is a square wave over the
    period with a 1/ω spectrum that biases every bin of the data's DFT.
    """
    x00 = np.asarray(x00, dtype=float)
    a = x00[..., :1] if start is None else start
    b = x00[..., -1:] if end is None else end
    return np.concatenate([x00, -x00 + a + b], axis=-1)


def steady_levels(x00: np.ndarray, rest: int, window: int) -> tuple[float, float]:
    """The levels of x₀₀ at rest before the step (the mean of its first ``rest`` samples) and at the
    end (the mean of its last ``window`` samples); with one sample each they are eq (3)'s."""
    x00 = np.asarray(x00, dtype=float)
    return float(np.mean(x00[: max(1, rest)])), float(np.mean(x00[-max(1, window):]))


def tail_continuation(x: np.ndarray, length: int) -> np.ndarray:
    """``length`` samples continuing ``x`` past its end: its slow exponential tail, or its last value.

    A step response that has not quite settled (the slow mode a PI zero leaves in a Ziegler–Nichols
    loop, say) breaks A6 by a fraction of a per cent, which the virtual response inherits exactly
    where the 2 % band and the overshoot limit are decided. Three samples h apart at the end give the
    tail's ratio ρ_h = (x₂ − x₁)/(x₁ − x₀) (Aitken's Δ²); for a decaying, non-oscillating tail the
    continuation is x_f + (x₂ − x_f) ρᵏ with x_f = x₂ + (x₂ − x₁) ρ_h/(1 − ρ_h), otherwise the
    last value is held.
    """
    x = np.asarray(x, dtype=float)
    if length <= 0:
        return np.zeros(0)
    n = x.size
    h = max(1, n // 10)
    if n < 2 * h + 1:
        return np.full(length, x[-1])
    x0, x1, x2 = x[n - 1 - 2 * h], x[n - 1 - h], x[n - 1]
    d1, d2 = x1 - x0, x2 - x1
    span = max(float(np.ptp(x)), 1e-300)
    if abs(d2) < 1e-12 * span or d1 == 0 or not 0 < d2 / d1 < 0.95:
        return np.full(length, x[-1])
    rho_h = d2 / d1
    xf = x2 + d2 * rho_h / (1 - rho_h)
    rho = rho_h ** (1.0 / h)
    return xf + (x2 - xf) * rho ** np.arange(1, length + 1)


def extend(x00: np.ndarray, hold: int, levels: tuple[float, float] | None = None) -> np.ndarray:
    """One period for eqs (2)–(3): ``x₀₀`` continued past its end (its settling tail) for ``hold`` ×
    its length and up to an even, FFT-friendly length, then extended periodically.

    With ``levels`` (start, end) the mirror is anchored on them and the continuation holds the end
    level (a noisy tail has no exponential to continue).
    """
    from scipy.fft import next_fast_len

    x00 = np.asarray(x00, dtype=float)
    # an even half period 2M with M FFT-friendly: the virtual loop's half-period transforms have length M
    extra = 2 * next_fast_len(-(-x00.size * (1 + hold) // 2)) - x00.size
    if levels is None:
        return periodic_extension(np.concatenate([x00, tail_continuation(x00, extra)]))
    start, end = levels
    return periodic_extension(np.concatenate([x00, np.full(extra, end)]), start=start, end=end)




def window_drift(x00: np.ndarray, window: int, name: str, tol: float = 0.005) -> list[str]:
    """A problem if the last ``window`` samples of x₀₀ drift: the means of their two halves differ by
    more than ``tol`` of x₀₀'s range and by more than four standard errors of the noise."""
    seg = np.asarray(x00, dtype=float)[-window:]
    half = seg.size // 2
    if half < 2:
        return []
    a, b = seg[:half], seg[half:]
    drift = abs(float(b.mean() - a.mean()))
    noise = float(np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size))
    span = float(np.ptp(x00)) or 1.0
    if drift > tol * span and drift > 4 * noise:
        return [f"{name} drifts by {100 * drift / span:.1f} % of its range over the last {window} samples: "
                "they are not steady, and the extension anchored on their mean is biased"]
    return []


def frf_relative_error(u_runs: np.ndarray, y_runs: np.ndarray, rest: int, window: int | None, pad: int,
                       hold: int = 0) -> np.ndarray:
    """Relative standard error of G(jω) = ȳ₀(jω)/ū₀(jω) from R repeated runs, at every rfft bin.

    Each run is put through the same extension as the average (its own rest and steady levels);
    ε(ω) = √((σ_ȳ/|ȳ|)² + (σ_ū/|ū|)²) with σ the standard error of the run average at the bin.
    The signal-to-noise ratios of the input *and* the output are used, not the scatter of the
    ratio: in closed loop, at bins where the noise dominates both, every run's ratio tends to
    −1/K₀ (the inverse of the controller that ran the experiment), so the ratios agree with each
    other while all being wrong.
    """
    def spectra(x_runs: np.ndarray) -> np.ndarray:
        x = np.asarray(x_runs, dtype=float)
        x = x - (x[:, :rest].mean(axis=1, keepdims=True) if rest > 0 else 0.0)
        x = np.concatenate([np.zeros((x.shape[0], pad)), x], axis=1)
        out = []
        for row in x:
            levels = steady_levels(row, max(rest, pad), window) if window else None
            out.append(rfft(extend(row, hold, levels)))
        return np.array(out)

    runs = u_runs.shape[0]
    if runs < 2:
        raise ValueError("the relative error of G needs at least two runs")
    su, sy = spectra(u_runs), spectra(y_runs)
    mu, my = su.mean(axis=0), sy.mean(axis=0)
    eu = su.std(axis=0, ddof=1) / np.sqrt(runs)
    ey = sy.std(axis=0, ddof=1) / np.sqrt(runs)
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.sqrt((ey / np.abs(my)) ** 2 + (eu / np.abs(mu)) ** 2)
    return np.where(np.isfinite(eps), eps, np.inf)



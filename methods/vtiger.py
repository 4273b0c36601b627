"""V-Tiger: virtual closed-loop time responses from one step experiment (v-tiger-virtual-time-response.txt).

From step-response data u₀₀, y₀₀ (open or closed loop) whose ends are in steady state (assumption
A6), the periodic extension of eqs (2)–(3) gives one period u₀, y₀ of a periodic signal (A1). For
any candidate controller K, with DFTs at the bins of eq (1):

    r₁(jω) = K⁻¹(jω) u₀(jω) + y₀(jω)                          (7)
    y(jω)  = r(jω)/r₁(jω) · y₀(jω)  [+ d/r₁ · K⁻¹u₀ + d_u/r₁ · K⁻¹y₀]   (8)
    u(jω)  = K(jω) (r(jω) − y(jω))                             (9)

with y = u = 0 at bins where r₁ = 0 (section 2.1), and the inverse DFT gives the closed-loop time
response of K without a model of G. :func:`virtual_response` does this for a whole population of
controllers at once (one batched FFT). Section 2.2 tunes θ by minimising the 2 % settling time of
the virtual response subject to overshoot, gain- and phase-margin constraints (margins from
G(jω) = y₀(jω)/u₀(jω) at the excited bins and K(jω)) and to K⁻¹ being stable (A4).

The periodic extension assumes that one half period holds the whole transient of the *evaluated*
loop too: a slow mode of a candidate loop (an integrating plant, a small integral gain) wraps
around into the next half period and biases the virtual response near the 2 % band. Such
candidates are refused (``rest_tolerance``). ``hold`` continues the step data's settling tail
``hold`` times its length before the extension, which lengthens the period without new data (the
data's ends must be close to steady, A6, which is checked).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from methods.base import Method, TuningResult
from methods.controllers import LinearController
from methods.errors import ConfigError, DataError
from methods.optim.base import PENALTY, Bounds, interval
from methods.optim.least_squares import LeastSquares

log = logging.getLogger(__name__)

#: Relative frequency step of the grid the margins are judged on (see :class:`VirtualLoop`).
MARGIN_GRID_STEP = 0.005


def _rfft(x, axis=-1):
    from scipy import fft

    return fft.rfft(x, axis=axis, workers=-1)


def _irfft(x, n, axis=-1):
    from scipy import fft

    return fft.irfft(x, n=n, axis=axis, workers=-1)


# -- data ---------------------------------------------------------------------------------------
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


def steady_state_problems(x: np.ndarray, name: str, fraction: float = 0.05, tol: float = 0.01) -> list[str]:
    """Assumption A6: the first and last ``fraction`` of ``x`` vary by less than ``tol`` of its range."""
    x = np.asarray(x, dtype=float)
    span = float(np.max(x) - np.min(x))
    if span == 0:
        return []
    m = max(4, int(fraction * x.size))
    out = []
    for where, seg in (("start", x[:m]), ("end", x[-m:])):
        # the range of the segment after a short moving average (robust to measurement noise)
        w = max(1, m // 8)
        smooth = np.convolve(seg, np.ones(w) / w, mode="valid")
        drift = float(np.ptp(smooth))
        if drift > tol * span:
            out.append(f"{name} is not in steady state at its {where} (varies by {100 * drift / span:.1f} % of its "
                       f"range over the {where}ing {100 * fraction:.0f} %; assumption A6)")
    return out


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
            out.append(_rfft(extend(row, hold, levels)))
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


# -- frequency responses -----------------------------------------------------------------------
def _powers(n_coef: int, n: int) -> np.ndarray:
    """z⁻ᵏ at the rfft bins of a length-n DFT, shape (n_coef, n//2 + 1)."""
    w = np.exp(-2j * np.pi * np.arange(n // 2 + 1) / n)
    return w[None, :] ** np.arange(n_coef)[:, None]


def controller_response(controller: LinearController, theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of K(θ) at the rfft bins: shapes (P, n//2+1) and (n//2+1,)."""
    nums = controller.numerators(np.atleast_2d(theta))
    den = controller.denominator
    width = max(nums.shape[1], den.size)
    zp = _powers(width, n)
    return nums @ zp[: nums.shape[1]], den @ zp[: den.size]


@dataclass(frozen=True, eq=False)
class VirtualResponse:
    """Virtual closed-loop responses of a population over the step segment.

    Attributes
    ----------
    t : ndarray (L,)
    y, u : ndarray (P, L)
        Output and input of each candidate's loop to the step reference.
    r : ndarray (L,)
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    r: np.ndarray


def virtual_response(u00: np.ndarray, y00: np.ndarray, r00: np.ndarray, controller: LinearController,
                     theta: np.ndarray, ts: float, hold: int = 0, d00: np.ndarray | None = None,
                     du00: np.ndarray | None = None, levels: Mapping[str, tuple[float, float]] | None = None
                     ) -> VirtualResponse:
    """Eqs (7)–(9) for every row of ``theta``; returns the responses over the first len(u₀₀) samples.

    Parameters
    ----------
    u00, y00 : ndarray (L,)
        Step-response data of the plant input and output (from rest at their initial values).
    r00 : ndarray (L,)
        The reference whose closed-loop response is wanted (the step of the experiment).
    hold : int
        Lengthen the period by continuing the data ``hold`` × L samples (see :func:`extend`).
    d00, du00 : ndarray (L,), optional
        Output and input disturbances, the optional terms of eq (8).
    levels : {"u": (start, end), "y": (start, end)}, optional
        Steady levels of noisy data to anchor the extension on (:func:`steady_levels`).
    """
    n_seg = u00.size
    levels = levels or {}
    ext = lambda x, key=None: extend(x, hold, levels.get(key))  # noqa: E731
    u0, y0, r = ext(u00, "u"), ext(y00, "y"), ext(r00)
    n = u0.size
    U0, Y0, R = _rfft(u0), _rfft(y0), _rfft(r)
    num, den = controller_response(controller, theta, n)
    with np.errstate(all="ignore"):
        kinv = den[None, :] / num  # K⁻¹(jω)
        r1 = kinv * U0 + Y0  # eq (7)
        zero = np.abs(r1) <= 1e-12 * np.max(np.abs(r1), axis=1, keepdims=True)
        safe = np.where(zero, 1.0, r1)
        Y = R / safe * Y0  # eq (8), reference term
        if d00 is not None:
            Y = Y + _rfft(ext(d00)) / safe * kinv * U0
        if du00 is not None:
            Y = Y + _rfft(ext(du00)) / safe * kinv * Y0
        Y = np.where(zero, 0.0, Y)
        if d00 is None and du00 is None:
            # eq (9) with eq (8): u = K r (1 − y₀/r₁) = (r/r₁) u₀, which needs no K at the integrator's DC bin
            U = np.where(zero, 0.0, R / safe * U0)
        else:
            U = np.where(zero, 0.0, num / den[None, :] * (R - Y))  # eq (9)
    y = _irfft(Y, n=n, axis=-1)[:, :n_seg]
    u = _irfft(U, n=n, axis=-1)[:, :n_seg]
    return VirtualResponse(t=np.arange(n_seg) * ts, y=y, u=u, r=np.asarray(r00, dtype=float))


class VirtualLoop:
    """The one-shot data prepared once (DFTs, z⁻ᵏ at the bins, G(jω)) for many candidate controllers.

    :meth:`response` is :func:`virtual_response` without recomputing the data's transforms, which a
    population optimiser calls thousands of times.
    """

    def __init__(self, u00: np.ndarray, y00: np.ndarray, r00: np.ndarray, controller: LinearController,
                 ts: float, hold: int = 0, single: bool = True, levels: Mapping[str, tuple[float, float]] | None = None,
                 frf_error: np.ndarray | None = None, max_frf_error: float | None = None, rest_window: int = 1):
        self.controller, self.ts, self.n_seg = controller, ts, u00.size
        # samples at the end of the period averaged for the residual (wrap-around check); 1: the last
        self.rest_window = max(1, int(rest_window))
        levels = levels or {}
        u0, y0, r = extend(u00, hold, levels.get("u")), extend(y00, hold, levels.get("y")), extend(r00, hold)
        self.n = n = u0.size
        U0, Y0, R = _rfft(u0), _rfft(y0), _rfft(r)
        # The extension is anti-periodic about its mean, so only DC and the odd bins carry anything:
        # every product below is formed on those bins alone.
        width = max(controller.numerator_matrix.shape[1], controller.denominator.size)
        self.sel = np.concatenate([[0], np.arange(1, n // 2 + 1, 2)])
        zp = _powers(width, n)[:, self.sel]
        # single precision (the optimiser's default) for the per-candidate products and transforms:
        # its figures are decided at the 1e-3 level (2 % band, rest tolerance), far above float32's
        # 1e-7; the reported figures of the tuned controller are recomputed in double precision
        self.cdtype, self.rdtype = (np.complex64, np.float32) if single else (np.complex128, np.float64)
        zp = zp.astype(self.cdtype)
        self.U0s, self.Y0s, self.Rs = (x[self.sel].astype(self.cdtype) for x in (U0, Y0, R))
        self.den = controller.denominator.astype(self.rdtype) @ zp[: controller.denominator.size]
        mag = np.abs(self.U0s)
        excited = mag > 1e-9 * mag.max()
        excited[0] = False  # DC: the controller's integrator makes K infinite there
        self.band_hz = None
        if frf_error is not None and max_frf_error is not None:
            # the band where the data determines G: from the lowest frequency up to where the
            # relative error (a running median over 5 bins, robust to single dips) passes the limit
            from scipy.ndimage import median_filter

            err = median_filter(np.asarray(frf_error)[self.sel], size=5, mode="nearest")
            over = np.flatnonzero((err > max_frf_error) & (np.arange(self.sel.size) > 0))
            if over.size:
                excited[over[0]:] = False
                self.band_hz = float(self.sel[max(over[0] - 1, 0)] / (n * ts))
        exc = np.flatnonzero(excited)  # positions in sel
        # The margins need the loop on a grid fine enough to interpolate its crossings, not on every
        # bin: above the lowest bins, keep one bin per 0.5 % step in frequency (≈ 460 per decade).
        # (The Nyquist count needs every bin: the angle of 1 + L must be followed continuously.)
        self.exc_all = exc
        self.g_over_den_all = self.Y0s[exc] / self.U0s[exc] / self.den[exc]
        cell = np.floor(np.log(np.maximum(self.sel[exc], 1)) / np.log1p(MARGIN_GRID_STEP))
        self.exc = exc = exc[np.unique(cell, return_index=True)[1]] if exc.size else exc
        self.omega = self.sel[exc] * 2 * np.pi / (n * ts)
        self.g_over_den = self.Y0s[exc] / self.U0s[exc] / self.den[exc]  # L = G·B/A with G = y₀/u₀
        # The candidate-independent factors of eqs (7)–(9), as separate real and imaginary planes:
        # the per-candidate arithmetic is done on real arrays, which numpy vectorises far better
        # than complex ones (complex division in particular).
        planes = lambda z: (np.ascontiguousarray(z.real, dtype=self.rdtype),  # noqa: E731
                            np.ascontiguousarray(z.imag, dtype=self.rdtype))
        self.zr, self.zi = planes(zp)
        self.y0_ri = planes(self.Y0s)
        self.du0_ri = planes(self.den * self.U0s)
        # (with the inverse DFT's 1/n folded in)
        self.ry0_ri, self.ru0_ri = planes(self.Rs * self.Y0s / n), planes(self.Rs * self.U0s / n)

    #: Candidates processed together: a block's working set (eight planes of a few thousand bins
    #: and its half-period responses) stays in the CPU cache, which makes the arithmetic about
    #: twice as fast as on the whole population at once.
    block = 8

    def loop(self, theta: np.ndarray, full: bool = False) -> np.ndarray:
        """The loop L(jω) = G(jω)K(jω) of every candidate at the margin grid's bins (``full``: at
        every excited bin), with G = y₀/u₀ from the data."""
        nums = self.controller.numerators(np.atleast_2d(theta)).astype(self.rdtype)
        exc, gd = (self.exc_all, self.g_over_den_all) if full else (self.exc, self.g_over_den)
        w = nums.shape[1]
        return (nums @ self.zr[:w, exc] + 1j * (nums @ self.zi[:w, exc])) * gd

    def _blocks(self, theta: np.ndarray):
        """Per block of candidates: (rows, 1/r₁ as real and imaginary planes, two work planes)."""
        nums = self.controller.numerators(np.atleast_2d(theta)).astype(self.rdtype)
        p, w = nums.shape
        size = min(self.block, p)
        planes = np.empty((8, size, self.zr.shape[1]), dtype=self.rdtype)
        (yr, yi), (dr, di) = self.y0_ri, self.du0_ri
        for s0 in range(0, p, size):
            k = min(size, p - s0)
            nr, ni, qr, qi, inv, gr, gi, tmp = planes[:, :k]
            np.matmul(nums[s0:s0 + k], self.zr[:w], out=nr)  # B(e^{jω}) at DC and the odd bins
            np.matmul(nums[s0:s0 + k], self.zi[:w], out=ni)
            with np.errstate(all="ignore"):
                np.multiply(nr, yr, out=qr)  # q = B r₁ = A u₀ + B y₀ (eq 7 times B)
                qr -= np.multiply(ni, yi, out=tmp)
                qr += dr
                np.multiply(nr, yi, out=qi)
                qi += np.multiply(ni, yr, out=tmp)
                qi += di
                np.multiply(qr, qr, out=inv)  # 1/|q|²
                inv += np.multiply(qi, qi, out=tmp)
                np.reciprocal(inv, out=inv)
                np.multiply(nr, qr, out=gr)  # B/q = 1/r₁
                gr += np.multiply(ni, qi, out=tmp)
                gr *= inv
                np.multiply(ni, qr, out=gi)
                gi -= np.multiply(nr, qi, out=tmp)
                gi *= inv
            yield slice(s0, s0 + k), gr, gi, (qr, qi)

    def _transform(self, gr: np.ndarray, gi: np.ndarray, factor: tuple[np.ndarray, np.ndarray],
                   work: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The first half period of the inverse DFT of (1/r₁)·factor, and the period's last sample
        (the mean of its last ``rest_window`` samples).

        The spectrum lives on DC and the odd bins m = 2l + 1 of a period n = 4M, so with
        Z_l = X_{2l+1}, x(k) = X₀/n + (2/n)·Σ_l [Re Z_l cos(π(2l+1)k/2M) − Im Z_l sin(π(2l+1)k/2M)]:
        a DCT-II and a DST-II of length M give the half period k < 2M (the other half is its
        mirror, x(k + 2M) = 2X₀/n − x(k)), at about half the cost of the full inverse real FFT.
        Bins where r₁ = 0 (q = 0) contribute nothing (section 2.1).
        """
        fr, fi = factor  # scaled by 1/n at construction (the inverse DFT's normalisation)
        zr, zi = work
        m = self.n // 4
        with np.errstate(all="ignore"):
            x, dc = self._half_period(gr, gi, fr, fi, zr, zi, m)
            if not np.isfinite(x[:, -1]).all():  # a non-finite bin spreads over the whole block
                for g in (gr, gi):
                    g[~np.isfinite(g)] = 0.0
                x, dc = self._half_period(gr, gi, fr, fi, zr, zi, m)
        # the period's end is the mirror of the half period's end: x(k + 2M) = 2X₀/n − x(k)
        end = x[:, -1] if self.rest_window == 1 else x[:, -self.rest_window:].mean(axis=1)
        return x, 2 * dc - end

    def _half_period(self, gr, gi, fr, fi, zr, zi, m):
        """(x over the half period, the DC term) for Z = (gr + j gi)(fr + j fi), see :meth:`_transform`."""
        from scipy import fft

        np.multiply(gr, fr, out=zr)  # Z = (1/r₁)·factor
        zr -= gi * fi
        np.multiply(gr, fi, out=zi)
        zi += gi * fr
        c = fft.dct(zr[:, 1:], type=2, axis=-1, workers=1)  # 2 Σ Re Z_l cos(π k (2l+1)/2M), k < M
        s = fft.dst(zi[:, 1:], type=2, axis=-1, workers=1)  # 2 Σ Im Z_l sin(π (k+1)(2l+1)/2M)
        dc = zr[:, :1]
        x = np.empty((zr.shape[0], 2 * m), dtype=self.rdtype)
        np.add(c, dc, out=x[:, :m])
        x[:, 1:m] -= s[:, : m - 1]
        # k = 2M − j: the cosine part changes sign, the sine part does not
        np.subtract(dc, c[:, :0:-1], out=x[:, m + 1:])
        x[:, m] = dc[:, 0]
        x[:, m:] -= s[:, ::-1]
        return x, dc[:, 0]

    def response(self, theta: np.ndarray, want_u: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(y (P, L), u (P, L) or None): the virtual step responses (the loop is :meth:`loop`).

        With K = B/A at the bins, eqs (7)–(9) are y = (B/q)·r·y₀ and u = (B/q)·r·u₀ with
        q = B·r₁ = A·u₀ + B·y₀, so B/q = 1/r₁. Sets ``last_residual``, |y| at the end of the period.
        """
        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        y = np.empty((p, self.n_seg), dtype=self.rdtype)
        u = np.empty((p, self.n_seg), dtype=self.rdtype) if want_u else None
        self.last_residual = np.empty(p, dtype=self.rdtype)
        for rows, gr, gi, work in self._blocks(theta):
            half, last = self._transform(gr, gi, self.ry0_ri, work)  # eq (8)
            y[rows] = half[:, : self.n_seg]
            # a loop that settles within the half period is back at rest at the end of the period
            self.last_residual[rows] = np.abs(last)
            if want_u:
                u[rows] = self._transform(gr, gi, self.ru0_ri, work)[0][:, : self.n_seg]  # eq (9) as (r/r₁) u₀
        return y, u

    def figures(self, theta: np.ndarray, t: np.ndarray, start: int) -> dict[str, np.ndarray]:
        """Overshoot and settling time of the virtual step responses from sample ``start`` on and
        the residual at the end of the period, block by block without keeping y (the optimiser's
        path)."""
        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        out = {key: np.empty(p) for key in ("overshoot_pct", "settling_time_s", "final", "last_residual")}
        out["finite"] = np.empty(p, dtype=bool)
        for rows, gr, gi, work in self._blocks(theta):
            half, last = self._transform(gr, gi, self.ry0_ri, work)
            figs = step_figures(t, half[:, start: self.n_seg], rise=False)
            for key in ("overshoot_pct", "settling_time_s", "final"):
                out[key][rows] = figs[key]
            out["last_residual"][rows] = np.abs(last)
            out["finite"][rows] = np.isfinite(last) & np.isfinite(figs["final"])
        return out


# -- step figures, vectorised over a population ------------------------------------------------
def step_figures(t: np.ndarray, y: np.ndarray, baseline: float = 0.0, threshold: float = 0.02,
                 tail: int | None = None, rise: bool = True) -> dict[str, np.ndarray]:
    """Overshoot (%), settling time (2 %) and rise time (10–90 %) of each row of ``y``.

    The definitions are python-control's ``step_info`` with the final value taken as the mean of
    the last ``tail`` samples (default 2 % of them, at least 3), which
    :func:`pipeline.validate.step_metrics` uses too. ``rise=False`` skips the rise time (NaN), which
    the optimiser does not need.
    """
    y = np.atleast_2d(y)
    if baseline:
        y = y - baseline
    p, n = y.shape
    tail = tail or max(3, n // 50)
    final = y[:, -tail:].mean(axis=1)
    with np.errstate(all="ignore"):
        peak = np.where(final >= 0, y.max(axis=1), -y.min(axis=1))  # max of sign(final)·y
        overshoot = np.where(np.abs(peak) > np.abs(final), 100 * (np.abs(peak) - np.abs(final)) / np.abs(final), 0.0)
        dev = np.divide(y, final[:, None])
        dev -= 1
        outside = np.abs(dev, out=dev) >= threshold
    back = np.argmax(outside[:, ::-1], axis=1)  # samples from the end to the last one outside the band
    last = np.where(outside[np.arange(p), n - 1 - back], n - 1 - back, -1)
    settled = last + 1
    settling = np.where(settled < n, t[np.minimum(settled, n - 1)], np.inf)
    if rise:
        sgn = np.sign(final)[:, None]
        lo = np.argmax(sgn * (y - 0.1 * final[:, None]) >= 0, axis=1)
        hi = np.argmax(sgn * (y - 0.9 * final[:, None]) >= 0, axis=1)
        rise_time = t[hi] - t[lo]
    else:
        rise_time = np.full(p, np.nan)
    bad = ~np.isfinite(final) | (final == 0)
    return {"overshoot_pct": np.where(bad, np.inf, overshoot), "settling_time_s": np.where(bad, np.inf, settling),
            "rise_time_s": np.where(bad, np.inf, rise_time), "final": final}


def frequency_margins(loop: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gain margin (dB) and phase margin (deg) of loop frequency responses L (P, F) on a grid ω (F,).

    GM = −20 log₁₀|L| where the phase crosses −180° (Im L changes sign with Re L < 0), the smallest
    over all crossings; PM = 180° + ∠L where |L| crosses 1, the smallest in magnitude. ``inf``
    where there is no crossing. L is interpolated linearly between grid points at each crossing.
    """
    loop = np.atleast_2d(loop)
    p, f = loop.shape
    gm = np.full(p, np.inf)
    pm = np.full(p, np.inf)
    if f < 2:
        return gm, pm
    a, b = loop[:, :-1], loop[:, 1:]
    rows, cols = np.nonzero((a.imag > 0) != (b.imag > 0))  # phase crossings of ±180° or 0°
    if rows.size:
        la, lb = a[rows, cols], b[rows, cols]
        frac = la.imag / (la.imag - lb.imag)
        re_x = la.real + frac * (lb.real - la.real)
        keep = re_x < 0
        with np.errstate(divide="ignore"):
            np.minimum.at(gm, rows[keep], -20 * np.log10(-re_x[keep]))
    mag = np.abs(loop)
    rows, cols = np.nonzero((mag[:, :-1] > 1) != (mag[:, 1:] > 1))  # gain crossings
    if rows.size:
        ma, mb = mag[rows, cols], mag[rows, cols + 1]
        frac = (1 - ma) / (mb - ma)
        l_x = a[rows, cols] + frac * (b[rows, cols] - a[rows, cols])
        margin = np.rad2deg(np.angle(-l_x))  # 180° + ∠L, in (−180°, 180°]
        best = np.full(p, np.inf)
        np.minimum.at(best, rows, np.abs(margin))
        # keep the sign of the crossing with the smallest |margin|
        sign = np.ones(p)
        hit = np.abs(margin) == best[rows]
        sign[rows[hit]] = np.sign(margin[hit])
        pm = np.where(np.isfinite(best), sign * best, np.inf)
    return gm, pm


def nyquist_encirclements(loop_full: np.ndarray) -> np.ndarray:
    """Net counter-clockwise encirclements of −1 by closed curves L (P, F) (the whole unit circle)."""
    w = loop_full + 1.0
    ang = np.unwrap(np.angle(w), axis=1)
    closing = np.angle(w[:, 0] / w[:, -1])
    return np.rint((ang[:, -1] - ang[:, 0] + closing) / (2 * np.pi)).astype(int)


# -- the method -----------------------------------------------------------------------------------
class VTiger(Method):
    """V-Tiger tuning (section 2.2): minimise the virtual 2 % settling time under constraints.

    Parameters
    ----------
    max_overshoot_pct, min_gain_margin_db, min_phase_margin_deg : float
        The constraints (paper: 3 %, 3 dB, 20°).
    min_zero_decay : float
        K⁻¹ must be stable with margin: every zero of K(θ) has |z| ≤ exp(−min_zero_decay·t_s), the
        discrete image of "real part at most −0.001 rad/s" (A4).
    hold : int
        Periodic-extension lengthening (see the module doc); 0 is the paper's plain extension.
    open_loop_unstable_poles : int
        Number of unstable poles of G, for the Nyquist criterion (0: stability from the margins).
    bounds : mapping, optional
        ``{lb, ub}``; None: ``search_range`` × the initial gains (paper: 0 … 2× ZN).
    search_range : [lo, hi]
        Multiples of the initial gains spanned when ``bounds`` is None.
    require_steady_state : bool
        Refuse data whose ends are not steady (A6) instead of warning.
    length_s : float, optional
        Use only the first ``length_s`` seconds of the step data (the paper's Fig. 5 varies it).
    rest_tolerance : float
        A candidate's virtual response must be back within this fraction of the step of rest at
        the end of the period; otherwise its loop has not settled within the half period, its tail
        wraps around, and its virtual response is not its step response (it is refused).
    steady_window_s : float, optional
        Noisy data: anchor the periodic extension on the mean of the last ``steady_window_s``
        seconds (which must be steady, A6) and on the mean of the rest before the step, instead
        of eq (3)'s single samples x₀₀(N/2) and x₀₀(1). None: eq (3) as printed. The wrap-around
        check then averages as many samples at the end of the period (a virtual response carries
        the data's noise, and one sample of it would decide ``rest_tolerance``).
    max_frf_error : float, optional
        Repeated experiments: judge the margins only on the band where the relative standard error
        of G(jω) = y₀/u₀, estimated from the runs (:func:`frf_relative_error`), stays below this.
        Above it the noise decides the estimate, and its random phase crossings would set the gain
        margin. None: every excited bin (the paper).
    """

    name = "vtiger"

    def __init__(self, max_overshoot_pct: float = 3.0, min_gain_margin_db: float = 3.0,
                 min_phase_margin_deg: float = 20.0, min_zero_decay: float = 0.001, hold: int = 0,
                 open_loop_unstable_poles: int = 0, bounds: Mapping[str, Any] | None = None,
                 search_range: Any = (0.0, 2.0), require_steady_state: bool = False, length_s: float | None = None,
                 rest_tolerance: float = 1e-3, steady_window_s: float | None = None,
                 max_frf_error: float | None = None, prefilter: Any = None):
        self.max_overshoot_pct = float(max_overshoot_pct)
        self.min_gain_margin_db = float(min_gain_margin_db)
        self.min_phase_margin_deg = float(min_phase_margin_deg)
        if min_zero_decay < 0:
            raise ConfigError("min_zero_decay", f"must be non-negative, got {min_zero_decay}")
        self.min_zero_decay = float(min_zero_decay)
        if not isinstance(hold, int) or hold < 0:
            raise ConfigError("hold", f"must be a whole number >= 0, got {hold!r}")
        self.hold = hold
        self.open_loop_unstable_poles = int(open_loop_unstable_poles)
        self.bounds = bounds
        self.search_range = search_range
        self.require_steady_state = bool(require_steady_state)
        if length_s is not None and not float(length_s) > 0:
            raise ConfigError("length_s", f"must be a positive number of seconds, got {length_s!r}")
        self.length_s = None if length_s is None else float(length_s)
        if not rest_tolerance > 0:
            raise ConfigError("rest_tolerance", f"must be positive, got {rest_tolerance}")
        self.rest_tolerance = float(rest_tolerance)
        if steady_window_s is not None and not float(steady_window_s) > 0:
            raise ConfigError("steady_window_s", f"must be a positive number of seconds, got {steady_window_s!r}")
        self.steady_window_s = None if steady_window_s is None else float(steady_window_s)
        if max_frf_error is not None and not float(max_frf_error) > 0:
            raise ConfigError("max_frf_error", f"must be positive, got {max_frf_error!r}")
        self.max_frf_error = None if max_frf_error is None else float(max_frf_error)
        self.prefilter = list(prefilter or [])

    # data ----------------------------------------------------------------------------------
    def step_data(self, data) -> dict[str, Any]:
        """u₀₀, y₀₀, r₀₀ relative to the rest before the step, the time from the step, and the A6 check.

        Eqs (2)–(3) mirror the data about the mean of its first and last values, so the first value
        must be the rest before the step. When the step is at the first sample (a simulation from
        rest), one sample of the rest (zeros) is put in front of the data.
        """
        src = data.meta.get("source", "data")
        n = data.n if self.length_s is None else min(data.n, int(round(self.length_s / data.ts)))
        if n < 8:
            raise ConfigError("method.length_s", f"{self.length_s} s leaves {n} samples: too few")
        r = np.asarray(data.r[:n], dtype=float)
        u_data, y_data = np.asarray(data.u[:n], dtype=float), np.asarray(data.y[:n], dtype=float)
        changed = np.flatnonzero(np.abs(r - r[0]) > 1e-12 * max(1.0, np.abs(r).max()))
        if changed.size == 0 and not np.any(r):
            raise DataError(src, "V-Tiger needs step-response data: r is zero")
        k_step = int(changed[0]) if changed.size else 0
        if k_step == 0:
            pad, rest = 1, (0.0, 0.0, 0.0)
        else:
            # the rest before the step: its mean (its first sample on noise-free data)
            pad, rest = 0, (float(np.mean(u_data[:k_step])), float(np.mean(y_data[:k_step])), float(r[0]))
        u00, y00, r00 = (np.concatenate([np.zeros(pad), x - x0]) for x, x0 in zip((u_data, y_data, r), rest))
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
        runs = (getattr(data, "u_runs", None), getattr(data, "y_runs", None))
        if self.max_frf_error is not None and runs[0] is not None and runs[1] is not None and runs[0].shape[0] > 1:
            frf_error = frf_relative_error(runs[0][:, :n], runs[1][:, :n], k_step, window if levels else None, pad,
                                           self.hold)
        elif self.max_frf_error is not None:
            log.warning("method.max_frf_error needs repeated runs (acquire.repeats > 1) to estimate the error of G: "
                        "margins are judged on every excited bin")
        for name, x in (("u00", u00), ("y00", y00)):
            span = float(np.ptp(x)) or 1.0
            pre = x[:k_step]
            if k_step > 3 and abs(np.mean(pre[k_step // 2:]) - np.mean(pre[: k_step // 2])) > 0.01 * span:
                problems.append(f"{name} is not at rest before the step (assumption A6)")
            problems += [p for p in steady_state_problems(x, name) if "its end" in p]
        if problems and self.require_steady_state:
            raise DataError(src, problems[0])
        for p in problems:
            log.warning("%s", p)
        t = (np.arange(u00.size) - (pad if k_step == 0 else k_step)) * data.ts
        return {"u00": u00, "y00": y00, "r00": r00, "t": t, "pad": pad, "k_step": k_step,
                "rest": rest, "levels": levels, "frf_error": frf_error, "rest_window": window, "warnings": problems}

    # criterion ------------------------------------------------------------------------------
    def evaluate(self, data, controller: LinearController, theta: np.ndarray, step: dict | None = None,
                 want_u: bool = False, precise: bool = False) -> dict[str, np.ndarray]:
        """Virtual figures of every row of ``theta``: overshoot, settling, margins, feasibility.

        ``precise`` evaluates in double precision (the reported figures); the optimiser's calls
        use single precision.
        """
        step = step or self.step_data(data)
        key = "model64" if precise else "model"
        model = step.get(key)
        if model is None or model.controller is not controller:
            model = step[key] = VirtualLoop(step["u00"], step["y00"], step["r00"], controller, data.ts, self.hold,
                                            single=not precise, levels=step["levels"], frf_error=step.get("frf_error"),
                                            max_frf_error=self.max_frf_error, rest_window=step["rest_window"])
        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        start = max(step["k_step"], step["pad"])
        nyquist = bool(self.open_loop_unstable_poles)
        # the frequency-domain checks first: they need K at a few hundred bins only
        full = model.loop(theta, full=nyquist)
        loop = full[:, np.searchsorted(model.exc_all, model.exc)] if nyquist else full  # margins on their grid
        gm, pm = frequency_margins(loop, model.omega)
        if model.band_hz is not None and loop.shape[1]:
            # Beyond the band the data cannot tell G: a loop still above unit gain at the band's edge
            # has its gain crossover out of sight (its phase margin is unknown: counted as -180 deg),
            # and a loop whose phase has not crossed -180 deg within the band is credited with the
            # gain margin it has at the edge, -20 log10 |L|, not with an infinite one.
            edge = np.abs(loop[:, -1])
            with np.errstate(divide="ignore"):
                pm = np.where(np.isinf(pm) & (edge >= 1.0), -180.0, pm)
                gm = np.where(np.isinf(gm), -20 * np.log10(edge), gm)
        stable_inv = _zeros_inside(controller.numerators(theta), np.exp(-self.min_zero_decay * data.ts))
        stable = np.ones(p, dtype=bool)
        if nyquist:  # the encirclements on every bin
            closed = np.concatenate([full, np.conj(full[:, ::-1])], axis=1)
            stable = nyquist_encirclements(closed) == self.open_loop_unstable_poles
        nan = np.full(p, np.nan)
        if precise or want_u:
            y, u = model.response(theta, want_u=want_u)
            figs = step_figures(step["t"][start:], y[:, start:], rise=precise)
            finite, residual, timed = np.all(np.isfinite(y), axis=1), model.last_residual, np.ones(p, dtype=bool)
        else:
            # The optimiser's path. As the paper argues, the time response of a loop without its
            # stability margins says nothing about the true one: candidates that fail A4, the
            # margins or the Nyquist count are not given one (their figures are NaN), which saves
            # a third of the work in a typical swarm. The others are done block by block.
            y = u = None
            timed = stable_inv & stable & (gm >= self.min_gain_margin_db) & (pm >= self.min_phase_margin_deg)
            figs = {"overshoot_pct": nan.copy(), "settling_time_s": nan.copy(), "rise_time_s": nan}
            finite, residual = np.ones(p, dtype=bool), np.zeros(p)
            if timed.any():
                part = model.figures(theta[timed], step["t"][start:], start)
                for key in ("overshoot_pct", "settling_time_s"):
                    figs[key][timed] = part[key]
                finite[timed], residual[timed] = part["finite"], part["last_residual"]
        # A candidate whose loop has not settled within the half period wraps its tail around the
        # periodic extension; its virtual response is then not its step response: refuse it.
        step_size = max(float(np.abs(step["r00"][-1])), 1e-300)
        wrap = residual / (self.rest_tolerance * step_size)
        return {"y": y, "u": u, "overshoot_pct": figs["overshoot_pct"], "settling_time_s": figs["settling_time_s"],
                "rise_time_s": figs["rise_time_s"], "gain_margin_db": gm, "phase_margin_deg": pm,
                "ok": stable_inv & stable & finite, "a4": stable_inv, "wrap": wrap, "timed": timed}

    def batch_cost(self, data, controller: LinearController, step: dict):
        horizon = step["u00"].size * data.ts

        def cost(theta: np.ndarray) -> np.ndarray:
            ev = self.evaluate(data, controller, theta, step)
            timed = ev["timed"]
            v_margin = (np.maximum(self.min_gain_margin_db - ev["gain_margin_db"], 0.0) / max(self.min_gain_margin_db, 1e-9)
                        + np.maximum(self.min_phase_margin_deg - ev["phase_margin_deg"], 0.0)
                        / max(self.min_phase_margin_deg, 1e-9))
            v_over = np.maximum(np.where(timed, ev["overshoot_pct"], 0.0) - self.max_overshoot_pct, 0.0) \
                / max(self.max_overshoot_pct, 1e-9)
            squash = lambda v: v / (1.0 + v)  # noqa: E731 - ranks violations within [0, 1)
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
        lo, hi = interval(self.search_range, "method.search_range", "[lo, hi] multiples of the initial gains")
        a, b = lo * np.asarray(theta0, dtype=float), hi * np.asarray(theta0, dtype=float)
        return Bounds(np.minimum(a, b), np.maximum(a, b))

    def tune(self, data, controller, optimiser, theta0, progress=None) -> TuningResult:
        t0 = time.perf_counter()
        if isinstance(optimiser, LeastSquares):
            raise ConfigError("optimiser", "vtiger is a constrained non-linear search; use optimiser=pso or cmaes")
        theta0 = np.asarray(theta0, dtype=float)
        step = self.step_data(data)
        init = self.evaluate(data, controller, theta0, step, precise=True)
        if not init["a4"][0]:
            raise ConfigError("acquire.initial_params", "the initial controller's inverse K^-1 is unstable (a zero "
                                                        "of K outside the allowed region, assumption A4)")
        bounds = self.resolve_bounds(controller, theta0)
        res = optimiser.minimize(self.batch_cost(data, controller, step), theta0, bounds, progress=progress)
        if res.cost >= PENALTY:
            raise DataError("method", "no candidate satisfied A4 (stable K^-1) or gave a finite response")
        horizon = step["u00"].size * data.ts
        best = self.evaluate(data, controller, res.x, step, want_u=True, precise=True)
        if res.cost >= 10 * horizon or best["wrap"][0] > 1:
            # (the best may be a candidate refused on its margins, whose time response the search
            # never computed: its wrap-around shows here)
            raise DataError(data.meta.get("source", "data"),
                            "no candidate's loop settles within the half period of the periodic extension: "
                            "the step data is too short for V-Tiger (record longer, or raise method.hold)")
        warnings = list(step["warnings"])
        if res.cost >= horizon:
            warnings.append("no candidate met every constraint: the tuned controller is the least infeasible one "
                            "(see the virtual_* metrics)")
            log.warning("%s", warnings[-1])
        elapsed = time.perf_counter() - t0
        metrics = {"virtual_overshoot_pct": float(best["overshoot_pct"][0]),
                   "virtual_settling_time_s": float(best["settling_time_s"][0]),
                   "virtual_gain_margin_db": float(best["gain_margin_db"][0]),
                   "virtual_phase_margin_deg": float(best["phase_margin_deg"][0]),
                   "initial_virtual_overshoot_pct": float(init["overshoot_pct"][0]),
                   "initial_virtual_settling_time_s": float(init["settling_time_s"][0]),
                   **({"virtual_band_hz": step["model64"].band_hz} if step["model64"].band_hz else {}),
                   "feasible": float(res.cost < step["u00"].size * data.ts),
                   "n_evals": float(res.n_evals)}
        pad = step["pad"]
        return TuningResult(method=self.name, controller=controller, theta=np.asarray(res.x, dtype=float),
                            names=controller.names, cost=float(res.cost), history=res.history, n_evals=res.n_evals,
                            tune_time_s=elapsed, metrics=metrics,
                            extras={"virtual_y": best["y"][0, pad:] + step["rest"][1],
                                    "virtual_u": best["u"][0, pad:] + step["rest"][0],
                                    "warnings": warnings, "message": res.message})


def _zeros_inside(nums: np.ndarray, radius: float) -> np.ndarray:
    """Rows whose polynomial (ascending z⁻¹) has every root strictly inside |z| < radius."""
    from methods.mvrft import stable_polynomials

    return stable_polynomials(nums, margin=1.0 - radius) if radius < 1.0 else stable_polynomials(nums)

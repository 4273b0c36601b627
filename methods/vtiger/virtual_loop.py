"""The virtual closed-loop response of any controller from one step experiment (eqs 7–9 of the
V-Tiger paper), for a whole population of controllers at once.

From the periodic extension u₀, y₀ of the step data (:mod:`methods.vtiger.extension`), for any
candidate controller K, with DFTs at the bins of eq (1):

    r₁(jω) = K⁻¹(jω) u₀(jω) + y₀(jω)                          (7)
    y(jω)  = r(jω)/r₁(jω) · y₀(jω)  [+ d/r₁ · K⁻¹u₀ + d_u/r₁ · K⁻¹y₀]   (8)
    u(jω)  = K(jω) (r(jω) − y(jω))                             (9)

with y = u = 0 at bins where r₁ = 0 (section 2.1), and the inverse DFT gives the closed-loop time
response of K without a model of G. :func:`virtual_response` is the reference implementation (one
batched FFT); :class:`VirtualLoop` prepares the data once for the thousands of candidates of a
population optimiser and evaluates them block by block.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from methods.core.controllers import LinearController
from methods.core.step import step_figures
from methods.vtiger.extension import extend, irfft, rfft

__all__ = ["MARGIN_GRID_STEP", "VirtualLoop", "VirtualResponse", "controller_response", "virtual_response"]

#: Relative frequency step of the grid the margins are judged on (see :class:`VirtualLoop`).
MARGIN_GRID_STEP = 0.005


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
    ext = lambda x, key=None: extend(x, hold, levels.get(key))
    u0, y0, r = ext(u00, "u"), ext(y00, "y"), ext(r00)
    n = u0.size
    U0, Y0, R = rfft(u0), rfft(y0), rfft(r)
    num, den = controller_response(controller, theta, n)
    with np.errstate(all="ignore"):
        kinv = den[None, :] / num  # K⁻¹(jω)
        r1 = kinv * U0 + Y0  # eq (7)
        zero = np.abs(r1) <= 1e-12 * np.max(np.abs(r1), axis=1, keepdims=True)
        safe = np.where(zero, 1.0, r1)
        Y = R / safe * Y0  # eq (8), reference term
        if d00 is not None:
            Y = Y + rfft(ext(d00)) / safe * kinv * U0
        if du00 is not None:
            Y = Y + rfft(ext(du00)) / safe * kinv * Y0
        Y = np.where(zero, 0.0, Y)
        if d00 is None and du00 is None:
            # eq (9) with eq (8): u = K r (1 − y₀/r₁) = (r/r₁) u₀, which needs no K at the integrator's DC bin
            U = np.where(zero, 0.0, R / safe * U0)
        else:
            U = np.where(zero, 0.0, num / den[None, :] * (R - Y))  # eq (9)
    y = irfft(Y, n=n, axis=-1)[:, :n_seg]
    u = irfft(U, n=n, axis=-1)[:, :n_seg]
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
        # The steady state a candidate's virtual step response is measured against: the step of r
        # times the loop's DC gain G(1)K(1)/(1 + G(1)K(1)), G(1) from the steady end of the data
        # (y₀₀/u₀₀ there: infinite for an integrating plant, whose u₀₀ returns to 0); 1 with integral action.
        self.step_size = float(np.asarray(r00, dtype=float)[-1])
        u_end = levels["u"][1] if "u" in levels else float(u00[-1])
        y_end = levels["y"][1] if "y" in levels else float(y00[-1])
        still = abs(u_end) <= 1e-6 * max(float(np.max(np.abs(u00))), 1e-300)
        self.plant_dc = np.inf if still else y_end / u_end
        u0, y0, r = extend(u00, hold, levels.get("u")), extend(y00, hold, levels.get("y")), extend(r00, hold)
        self.n = n = u0.size
        U0, Y0, R = rfft(u0), rfft(y0), rfft(r)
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
        planes = lambda z: (np.ascontiguousarray(z.real, dtype=self.rdtype),
                            np.ascontiguousarray(z.imag, dtype=self.rdtype))
        self.zr, self.zi = planes(zp)
        self.y0_ri = planes(self.Y0s)
        self.du0_ri = planes(self.den * self.U0s)
        # (with the inverse DFT's 1/n folded in)
        self.ry0_ri, self.ru0_ri = planes(self.Rs * self.Y0s / n), planes(self.Rs * self.U0s / n)

    def steady(self, theta: np.ndarray) -> np.ndarray:
        """The steady state of each candidate's virtual step response (see ``__init__``), shape (P,)."""
        theta = np.atleast_2d(theta)
        den = np.asarray(self.controller.denominator, dtype=float)
        nums = self.controller.numerators(theta)
        den1, num1 = float(np.sum(den)), nums.sum(axis=1)
        if not np.isfinite(self.plant_dc):  # an integrating plant: the loop follows the step
            return np.full(theta.shape[0], self.step_size)
        with np.errstate(all="ignore"):
            if den1 != 0:
                k1 = num1 / den1
            else:  # K's pole at z = 1: integral action, unless the candidate's zero cancels it (KI = 0),
                # where K(1) is the ratio of the derivatives in z⁻¹ (L'Hôpital)
                cancels = np.abs(num1) <= 1e-12 * np.maximum(np.sum(np.abs(nums), axis=1), 1e-300)
                powers = np.arange(max(nums.shape[1], den.size), dtype=float)
                k1 = np.where(cancels, (nums @ powers[: nums.shape[1]]) / float(den @ powers[: den.size]), np.inf)
            gk = self.plant_dc * k1
            return np.where(np.isinf(gk), self.step_size, self.step_size * gk / (1.0 + gk))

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
        """Overshoot and settling time of the virtual step responses from sample ``start`` on (against
        their steady states, :meth:`steady`) and the residual at the end of the period, block by
        block without keeping y (the optimiser's path)."""
        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        out = {key: np.empty(p) for key in ("overshoot_pct", "settling_time_s", "final", "last_residual")}
        out["finite"] = np.empty(p, dtype=bool)
        steady = self.steady(theta)
        for rows, gr, gi, work in self._blocks(theta):
            half, last = self._transform(gr, gi, self.ry0_ri, work)
            figs = step_figures(t, half[:, start: self.n_seg], rise=False, final=steady[rows])
            for key in ("overshoot_pct", "settling_time_s", "final"):
                out[key][rows] = figs[key]
            out["last_residual"][rows] = np.abs(last)
            out["finite"][rows] = np.isfinite(last) & np.isfinite(figs["final"])
        return out



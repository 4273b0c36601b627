"""Loop analysis shared by the methods and the validate stage: polynomial stability, closed-loop
poles, gain and phase margins, and the Nyquist count.

Polynomials are in ascending powers of z⁻¹ (the form :class:`~methods.core.transfer.DiscreteTF`
stores), and every batched function works on a whole population of candidates at once.

>>> import numpy as np
>>> stable_polynomials(np.array([[1.0, -0.5], [1.0, -1.5]])).tolist()
[True, False]
"""

from __future__ import annotations

import numpy as np

from methods.core.errors import ConfigError
from methods.core.transfer import DiscreteTF

__all__ = [
    "characteristic_polynomial",
    "closed_loop_poles",
    "frequency_margins",
    "loop_margins",
    "nyquist_encirclements",
    "stable_polynomials",
    "zeros_inside",
]


def stable_polynomials(p: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """For rows p(z⁻¹) = p₀ + p₁z⁻¹ + …: True where p₀ ≠ 0 and every root lies inside |z| < 1 − margin.

    The roots of all rows are the eigenvalues of a stack of companion matrices (one batched call).
    """
    p = np.atleast_2d(np.asarray(p, dtype=float))
    ok = np.abs(p[:, 0]) > 1e-12 * np.maximum(np.abs(p).max(axis=1), 1e-300)
    m = p.shape[1] - 1
    if m == 0:
        return ok
    q = p[:, 1:] / np.where(ok, p[:, 0], 1.0)[:, None]
    if m == 1:
        return ok & (np.abs(q[:, 0]) < 1.0 - margin)
    if m == 2 and margin == 0.0:
        # Jury's conditions for z² + q₁z + q₂: |q₂| < 1 and |q₁| < 1 + q₂
        return ok & (np.abs(q[:, 1]) < 1.0) & (np.abs(q[:, 0]) < 1.0 + q[:, 1])
    comp = np.zeros((p.shape[0], m, m))
    comp[:, 0, :] = -q
    if m > 1:
        comp[:, np.arange(1, m), np.arange(m - 1)] = 1.0
    with np.errstate(all="ignore"):
        rad = np.abs(np.linalg.eigvals(comp)).max(axis=1)
    return ok & np.isfinite(rad) & (rad < 1.0 - margin)


def zeros_inside(nums: np.ndarray, radius: float) -> np.ndarray:
    """Rows whose polynomial (ascending z⁻¹) has every root strictly inside |z| < radius."""
    return stable_polynomials(nums, margin=1.0 - radius) if radius < 1.0 else stable_polynomials(nums)


def _pad_add(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    n = max(p.size, q.size)
    return np.pad(p, (0, n - p.size)) + np.pad(q, (0, n - q.size))


def characteristic_polynomial(g: DiscreteTF, c: DiscreteTF) -> np.ndarray:
    """A_G A_C + B_G B_C in ascending powers of z⁻¹ (roots in z are the closed-loop poles)."""
    return _pad_add(np.convolve(g.a, c.a), np.convolve(g.b, c.b))


def closed_loop_poles(g: DiscreteTF, c: DiscreteTF) -> np.ndarray:
    """Poles of the loop of plant ``g`` and feedback controller ``c``."""
    p = np.trim_zeros(characteristic_polynomial(g, c), "b")
    return np.roots(p) if p.size > 1 else np.array([])


def _without_common_ones(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``b``, ``a`` (ascending powers of z⁻¹) with the factors (1 − z⁻¹) they share divided out: a
    PID with KI = 0 over the PID's common denominator has a pole and a zero at z = 1 that cancel."""
    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    scale_b, scale_a = np.sum(np.abs(b)) or 1.0, np.sum(np.abs(a)) or 1.0
    while b.size > 1 and a.size > 1 and abs(np.sum(b)) <= 1e-12 * scale_b and abs(np.sum(a)) <= 1e-12 * scale_a:
        b, a = (-np.cumsum(p)[:-1] for p in (b, a))  # p(x) = (x − 1) q(x) with x = z⁻¹: q = −cumsum(p)
    return b, a


def has_integrator(tf: DiscreteTF) -> bool:
    """Whether ``tf`` has a pole at z = 1 that its zeros do not cancel (integral action: its loop
    follows a step exactly)."""
    b, a = _without_common_ones(tf.b, tf.a)
    return bool(a.size > 1 and abs(np.sum(a)) <= 1e-12 * (np.sum(np.abs(a)) or 1.0) and abs(np.sum(b)) > 0)


def closed_loop_dc_gain(g: DiscreteTF, c: DiscreteTF, reference: DiscreteTF | None = None) -> float:
    """T(1): the steady output per unit step of r of the loop u = C_r r − C y around the plant ``g``
    (``reference`` is C_r; None: C_r = C, the 1-DOF loop on e = r − y).

    T = C_r G / (1 + C G), evaluated on the polynomials at z = 1, so a pole at z = 1 in C or G (integral
    action) gives 1 exactly. NaN where the characteristic polynomial vanishes at z = 1 (no steady state).

    >>> from methods.core.transfer import DiscreteTF
    >>> g = DiscreteTF([0.0, 0.5], [1.0, -0.5], 0.1)                    # G(1) = 1
    >>> closed_loop_dc_gain(g, DiscreteTF([2.0], [1.0], 0.1))             # P control: 2/(1 + 2)
    0.6666666666666666
    >>> closed_loop_dc_gain(g, DiscreteTF([1.0, 0.0], [1.0, -1.0], 0.1))  # integral action
    1.0
    """
    (gb, ga), (cb, ca) = _without_common_ones(g.b, g.a), _without_common_ones(c.b, c.a)
    bg, ag, bc, ac = (float(np.sum(p)) for p in (gb, ga, cb, ca))
    char = ag * ac + bg * bc
    if char == 0 or not np.isfinite(char):
        return float("nan")
    if reference is None:
        return bg * bc / char
    br, ar = (float(np.sum(p)) for p in _without_common_ones(reference.b, reference.a))
    return float("nan") if ar == 0 else br * bg * ac / (ar * char)


def require_stabilising(g: DiscreteTF, c: DiscreteTF, key: str) -> None:
    """Refuse a controller ``c`` that does not stabilise the plant model ``g`` (its closed-loop
    poles on or outside the unit circle), naming the config ``key`` of its gains."""
    poles = closed_loop_poles(g, c)
    radius = float(np.max(np.abs(poles))) if poles.size else 0.0
    if radius >= 1.0 + 1e-9:
        raise ConfigError(key, f"the initial controller does not stabilise the plant (closed-loop pole radius "
                               f"{radius:.4f})")


def frequency_margins(loop: np.ndarray, omega: np.ndarray, nearest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Gain margin (dB) and phase margin (deg) of loop frequency responses L (P, F) on a grid ω (F,).

    GM = −20 log₁₀|L| where the phase crosses −180° (Im L changes sign with Re L < 0), the smallest
    over all crossings (a design constraint's reading: a crossing with |L| > 1 below the crossover
    counts); ``nearest``: the one nearest 0 dB, as python-control's ``stability_margins`` and
    :func:`loop_margins` report it (the reading of a loop's figures, which a near-180° phase at
    low frequency, an integrator on each side, does not swamp). PM = 180° + ∠L where |L| crosses
    1, the smallest in magnitude. ``inf`` where there is no crossing. L is interpolated linearly
    between grid points at each crossing.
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
            db = -20 * np.log10(-re_x[keep])
        if nearest:
            best = np.full(p, np.inf)
            np.minimum.at(best, rows[keep], np.abs(db))
            hit = np.abs(db) == best[rows[keep]]
            gm[rows[keep][hit]] = db[hit]
        else:
            np.minimum.at(gm, rows[keep], db)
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


def crossover_margins(loop: np.ndarray, omega: np.ndarray) -> dict[str, float]:
    """Gain and phase margins of one loop frequency response L on the grid ω, read as
    python-control's ``stability_margins`` reads them (:func:`frequency_margins` with
    ``nearest``), and the crossover frequencies they are read at (linear in log ω between grid
    points): ``gain_margin_db`` at ``phase_crossover_rad_s``, ``phase_margin_deg`` at
    ``gain_crossover_rad_s``; a margin without a crossing is absent."""
    gm, pm = frequency_margins(loop[None, :], omega, nearest=True)
    out: dict[str, float] = {}
    mag = np.abs(loop)
    if np.isfinite(pm[0]):
        out["phase_margin_deg"] = float(pm[0])
        i = np.flatnonzero((mag[:-1] > 1) != (mag[1:] > 1))
        margin = np.rad2deg(np.angle(-loop[i]))
        out["gain_crossover_rad_s"] = _crossing(omega, mag - 1, int(i[np.argmin(np.abs(np.abs(margin) - abs(pm[0])))]))
    if np.isfinite(gm[0]):
        out["gain_margin_db"] = float(gm[0])
        k = np.flatnonzero(((loop.imag[:-1] > 0) != (loop.imag[1:] > 0)) & (loop.real[:-1] < 0))
        if k.size:  # (the crossing the margin is read at)
            db = -20 * np.log10(np.abs(loop[k]))
            out["phase_crossover_rad_s"] = _crossing(omega, loop.imag, int(k[np.argmin(np.abs(db - gm[0]))]))
    return out


def _crossing(w: np.ndarray, f: np.ndarray, i: int) -> float:
    """Where ``f`` crosses zero between grid points i and i + 1 (linear in log frequency)."""
    a, b = f[i], f[i + 1]
    frac = a / (a - b) if a != b else 0.0
    return float(np.exp(np.log(w[i]) + frac * (np.log(w[i + 1]) - np.log(w[i]))))


def loop_margins(g: DiscreteTF, c: DiscreteTF, points: int = 4000) -> dict[str, float]:
    """Closed-loop stability, the gain/phase margins of the loop L = G C and their crossover frequencies.

    ``phase_crossover_rad_s`` is where the phase crosses −180° (the gain margin is read there),
    ``gain_crossover_rad_s`` where |L| crosses 1 (the phase margin).

    Stability comes from the roots of the characteristic polynomial. The margins are read as
    python-control's ``stability_margins`` reads them (:func:`crossover_margins`; a test checks
    them against it) on the loop's frequency response over 5 decades below the Nyquist frequency,
    with G(e^{jω}) and C(e^{jω}) evaluated separately and multiplied: one polynomial (or
    state-space) product with poles at z = 1 in both factors, as in a PID on an integrating plant,
    loses all accuracy at low frequency and yields spurious crossings. (python-control on the same
    FRD gives the same figures 50× slower: it fits splines through 4000 points.)
    """
    poles = closed_loop_poles(g, c)
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    out = {"closed_loop_stable": float(rho < 1.0), "closed_loop_pole_radius": rho}
    nyquist = np.pi / g.ts
    w = np.logspace(np.log10(nyquist) - 5, np.log10(nyquist * 0.9999), points)
    with np.errstate(all="ignore"):
        lw = g.freqresp(w) * c.freqresp(w)
    ok = np.isfinite(lw)
    if ok.sum() < 2:
        return out
    out.update(crossover_margins(lw[ok], w[ok]))
    return out

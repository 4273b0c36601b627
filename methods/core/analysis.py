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
    "closed_loop_radius",
    "frequency_margins",
    "loop_margins",
    "nyquist_encirclements",
    "spectral_radius",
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
    """p + q, polynomials in ascending powers of z⁻¹ (the shorter one extended by zeros)."""
    long, short = (p, q) if p.size >= q.size else (q, p)
    out = np.array(long, dtype=np.result_type(p, q, float))
    out[: short.size] += short
    return out


def characteristic_polynomial(g: DiscreteTF, c: DiscreteTF) -> np.ndarray:
    """A_G A_C + B_G B_C in ascending powers of z⁻¹ (roots in z are the closed-loop poles)."""
    return _pad_add(np.convolve(g.a, c.a), np.convolve(g.b, c.b))


def closed_loop_poles(g: DiscreteTF, c: DiscreteTF) -> np.ndarray:
    """Poles of the loop of plant ``g`` and feedback controller ``c`` (every root: for the largest
    one of a long delay's loop, :func:`closed_loop_radius` is faster)."""
    p = np.trim_zeros(characteristic_polynomial(g, c), "b")
    return np.roots(p) if p.size > 1 else np.array([])


#: Up to this delay (in samples) the closed-loop poles are the companion matrix's eigenvalues.
ROOTS_DEGREE = 120


def closed_loop_radius(g: DiscreteTF, c: DiscreteTF) -> float:
    """The largest closed-loop pole magnitude of plant ``g`` and feedback controller ``c`` (< 1: stable).

    A plant with a long delay d (more than :data:`ROOTS_DEGREE` samples) gives a characteristic
    polynomial Q(x) + xᵈ R(x) of degree ≥ d in x = z⁻¹ (Q = A_G A_C, R = B_G' B_C with B_G = xᵈ B_G'):
    its roots are not computed as eigenvalues of a d × d companion matrix (a second for d = 1000)
    but as the d roots of the ring xᵈ = −Q(x)/R(x), one per branch of the d-th root, by fixed-point
    iteration (a contraction for large d), plus the roots near Q's own, all refined by Newton's
    method. A count of the roots beyond 1.00001 times the largest (the argument principle) confirms
    it; where it does not, the roots are computed after all.
    """
    d = g.relative_degree
    if d <= ROOTS_DEGREE:
        return spectral_radius(characteristic_polynomial(g, c))
    q, r = np.convolve(g.a, c.a), np.convolve(g.b[d:], c.b)
    p = _pad_add(q, np.concatenate([np.zeros(d), r]))  # (the characteristic polynomial Q + xᵈ R)
    ring = _ring_roots(q, r, d)
    with np.errstate(all="ignore"):
        ring = ring[np.abs(ring) <= 1.001 * np.nanmin(np.abs(ring))]  # (the largest |z| = 1/|x| only)
    x = np.concatenate([ring, np.roots(np.trim_zeros(q, "b")[::-1])])
    k = np.arange(p.size)
    with np.errstate(all="ignore"):
        for _ in range(60):  # (quadratic from the ring; linear into a cluster of Q's roots near z = 1)
            powers = np.cumprod(np.column_stack([np.ones_like(x), np.repeat(x[:, None], k.size - 2, axis=1)]),
                                axis=1)  # (x^0 … x^(n−1) for the few candidates at once)
            step = (powers @ p[:-1] + powers[:, -1] * x * p[-1]) / (powers @ (k[1:] * p[1:]))
            x = x - step
            if np.all(~np.isfinite(step) | (np.abs(step) <= 1e-12 * np.abs(x))):
                break
        done = np.isfinite(x) & (np.abs(step) <= 1e-9 * np.abs(x)) & (np.abs(x) > 0)
    if not np.any(done):
        return spectral_radius(p)
    radius = float(np.max(1.0 / np.abs(x[done])))
    p = np.trim_zeros(p, "b")
    confirmed = _roots_outside(p, np.log(radius) + 1e-5) == 0  # (none beyond radius (1 + 1e-5))
    if confirmed and radius < 1.0 <= radius * (1 + 1e-5):
        confirmed = _roots_outside(p, 0.0) == 0  # (and none beyond the unit circle: stable)
    return radius if confirmed else spectral_radius(p)


def schur_stable(a: np.ndarray) -> bool:
    """True if every root of a(z⁻¹) = a₀ + a₁z⁻¹ + … + aₙz⁻ⁿ lies strictly inside the unit circle.

    The Schur–Cohn step-down (Levinson) recursion: the reflection coefficients kₘ = aₘ/a₀ of the
    polynomial and of its step-downs (aᵢ − kₘ aₘ₋ᵢ)/(1 − kₘ²) all have |kₘ| < 1 exactly when it is
    stable (the Jury test), in O(n²) operations on plain floats: the check a model search runs on
    every candidate, with no eigenvalues.

    >>> schur_stable(np.array([1.0, -1.5, 0.56])), schur_stable(np.array([1.0, -1.5, 0.5]))
    (True, False)
    """
    c = np.asarray(a, dtype=float).ravel().tolist()
    while c and c[-1] == 0.0:  # (trailing zero coefficients: a lower degree)
        c.pop()
    if not all(np.isfinite(c)) or not c or c[0] == 0.0:
        return False
    for m in range(len(c) - 1, 0, -1):
        k = c[m] / c[0]
        if not abs(k) < 1.0:
            return False
        c = [(c[i] - k * c[m - i]) / (1.0 - k * k) for i in range(m)]
    return True


def spectral_radius(p: np.ndarray) -> float:
    """max |z| over the roots of p(z⁻¹) = p₀ + p₁z⁻¹ + … + pₙz⁻ⁿ (ascending powers of z⁻¹).

    >>> round(spectral_radius(np.array([1.0, -1.5, 0.5])), 12)   # (1 − z⁻¹)(1 − 0.5z⁻¹)
    1.0
    """
    p = np.trim_zeros(np.asarray(p, dtype=float), "b")  # (trailing zeros: roots at z = 0)
    if p.size <= 1:
        return 0.0
    if not np.all(np.isfinite(p)) or p[0] == 0.0:
        return float("inf")
    return float(np.max(np.abs(np.roots(p))))


def _ring_roots(q: np.ndarray, r: np.ndarray, d: int, iterations: int = 200) -> np.ndarray:
    """The d roots x of Q(x) + xᵈ R(x) on its ring: x = (−Q(x)/R(x))^{1/d} e^{2πik/d}, k = 0 … d−1."""
    branch = np.exp(2j * np.pi * np.arange(d) / d)
    x = branch * np.exp(np.log(abs(q[0] / r[0])) / d) * np.exp(1j * np.pi / d) if r[0] != 0 else branch
    qa, ra = np.trim_zeros(q, "b")[::-1], np.trim_zeros(r, "b")[::-1]
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            h = -np.polyval(qa, x) / np.polyval(ra, x)
            new = np.exp((np.log(np.abs(h)) + 1j * np.angle(h)) / d) * branch
            if np.nanmax(np.abs(new - x)) < 1e-14:
                return new
            x = new
    return x


def _roots_outside(p: np.ndarray, log_rho: float, max_m: int = 1 << 20) -> int | None:
    """How many roots of p(z⁻¹) lie outside |z| = exp(log_rho) (the argument principle: minus the
    winding number about 0 of Σ pₖ ρ⁻ᵏ e^{−jωk}, by FFT on a grid where the phase moves less than
    π/2 between points, and the same count on a grid of twice as many: near a cluster of roots at
    the circle the curve passes close to 0 between the points of a coarse grid and can seem to
    wind); None when ``max_m`` points do not resolve it (a root that close to the circle)."""
    with np.errstate(divide="ignore"):
        log_c = np.log(np.abs(p)) - np.arange(p.size) * log_rho
    c = np.sign(p) * np.exp(log_c - np.max(log_c))  # (scaled: ρ⁻ᵏ over a thousand powers would overflow)
    m = 1 << max(int(np.ceil(np.log2(16 * p.size))), 6)
    coarse = _winding(np.fft.fft(c, m))
    while 2 * m <= max_m:
        fine = _winding(np.fft.fft(c, 2 * m))
        if coarse is not None and coarse == fine:
            return max(coarse, 0)
        coarse, m = fine, 2 * m
    return None


def _winding(v: np.ndarray) -> int | None:
    """Minus the winding number about 0 of the closed polygon ``v``; None where a step of its phase
    reaches π/2 (too coarse to tell)."""
    with np.errstate(all="ignore"):
        step = np.angle(np.roll(v, -1) / v)
    if not np.max(np.abs(step)) < np.pi / 2:
        return None
    return int(round(-np.sum(step) / (2 * np.pi)))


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
    radius = closed_loop_radius(g, c)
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
    rho = closed_loop_radius(g, c)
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

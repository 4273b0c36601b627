"""The prediction of a tuned 1-DOF loop from arbitrary data: a low-order output-error model.

The plant model is y = q^{-d} B(q⁻¹)/F(q⁻¹) u + e with deg B = deg F − 1 = n − 1 (an output-error
model: the noise enters at the output, unfiltered, as a sensor's does). The fit minimises the
simulation error Σ e² (prediction error method for OE), started from the Steiglitz–McBride
estimate and refined by Gauss–Newton (scipy ``least_squares``). The order n and the delay d are
chosen by the simulation error on held-out data: every candidate (the delays of a scan, see
:func:`fit_oe`, and of an FIR fit) is fitted on the first ``1 − HOLDOUT`` of the record by
Steiglitz–McBride and simulated over the whole, its error counted on the rest; the smallest n
within 5 % of the best wins (parsimony), then the model is refitted on the whole record, and the
delays the data cannot tell from the chosen one are reported. The band draws parameters from their
covariance σ² (JᵀJ)⁻¹. On closed-loop data u is correlated with the noise through the feedback,
which biases a direct fit in proportion to the noise-to-signal power: small for a well-excited
loop, and the band cannot show it.

The model serves only to check a tuned controller; the tuning methods stay model-free.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize, signal
from scipy.linalg import lapack, solve_toeplitz

from methods.core.analysis import schur_stable
from methods.core.errors import DataError
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.core.transfer import DiscreteTF
from methods.predict.common import bands_from, closed_loop_output, models_figures, starts_warm, window_cost

#: Model orders tried, and the share of the record held out to choose among them.
ORDERS = (1, 2, 3, 4)
HOLDOUT = 0.3
#: Parameter draws for the band.
DRAWS = 16
#: The least held-out fit (%) of a model that may predict anything.
MIN_FIT = 30.0
#: A loop that has not settled within the record: the model's step response runs this many times
#: the record (the model, not the record, bounds what it can tell).
HORIZON = 5
#: A structure whose held-out error is within this factor of the best one's is a rival (the best
#: ``MAX_RIVALS`` of them widen the band).
RIVAL = 2.0
MAX_RIVALS = 4


@dataclass(frozen=True, eq=False)
class OEModel:
    """An output-error model q^{-delay} B/F with its parameter covariance.

    Attributes
    ----------
    b, f : ndarray
        B (n coefficients, from q^{-delay}) and F (1, f₁, …, fₙ).
    delay : int
    cov : ndarray (2n, 2n)
        Covariance of (b, f₁…fₙ).
    sigma : float
        Std of the simulation error.
    fit_pct : float
        100 (1 − ‖e‖/‖y − ȳ‖) on the held-out part (‖y − ȳ‖ from the whole record's variance), when
        the order was chosen.
    rivals : tuple of DiscreteTF
        The other structures (order, delay) that fitted the held-out data almost as well
        (``RIVAL``): their spread is the model-structure uncertainty.
    rival_delays : tuple of int
        Other delays (samples) whose held-out error lies within its noise of this model's: the
        data cannot tell them apart from ``delay``.
    """

    b: np.ndarray
    f: np.ndarray
    delay: int
    ts: float
    cov: np.ndarray
    sigma: float
    fit_pct: float = float("nan")
    rivals: tuple[DiscreteTF, ...] = ()
    rival_delays: tuple[int, ...] = ()

    @property
    def order(self) -> int:
        return self.f.size - 1

    def tf(self, theta: np.ndarray | None = None) -> DiscreteTF:
        n = self.order
        b, f = (self.b, self.f) if theta is None else (theta[:n], np.concatenate([[1.0], theta[n:]]))
        return DiscreteTF(np.concatenate([np.zeros(self.delay), b]), f, self.ts)

    @property
    def theta(self) -> np.ndarray:
        return np.concatenate([self.b, self.f[1:]])


def _simulate(theta: np.ndarray, n: int, d: int, u: np.ndarray) -> np.ndarray:
    """q^{-d} B/F u from rest (B/F filters u, then the delay shifts it: a filter of n taps, not d + n)."""
    b, f = theta[:n], np.concatenate([[1.0], theta[n:]])
    y = np.zeros(u.size)
    if d < u.size:
        y[d:] = signal.lfilter(b, f, u[: u.size - d])
    return y


def _start(u: np.ndarray, y: np.ndarray, n: int, d: int, iterations: int = 8,
           theta: np.ndarray | None = None) -> np.ndarray:
    """Steiglitz–McBride: ARX least squares on data filtered by 1/F of the previous fit (from
    ``theta``, an earlier call's result on the same data: its iterations continue exactly)."""
    ud = np.concatenate([np.zeros(d), u[: u.size - d]])
    both = np.vstack([ud, y])
    f = np.array([1.0]) if theta is None else np.concatenate([[1.0], theta[n:]])
    theta = np.zeros(2 * n) if theta is None else theta.copy()
    m = u.size - n
    phi = np.empty((m, 2 * n))
    for _ in range(iterations):
        # (1/F = 1 in the first iteration; u and y through one filter call)
        uf, yf = (ud, y) if f.size == 1 else signal.lfilter([1.0], f, both)
        for i in range(n):
            phi[:, i] = uf[n - i: n - i + m]
            phi[:, n + i] = -yf[n - i - 1: n - i - 1 + m]
        theta = _least_squares(phi, yf[n:])
        f = np.concatenate([[1.0], theta[n:]])
        if not schur_stable(f):  # reflect unstable poles inside before filtering
            roots = _roots(f)
            f = np.real(np.poly(np.where(np.abs(roots) >= 1, 0.999 / np.conj(roots), roots)))
            theta[n:] = f[1:]
    return theta


def _roots(f: np.ndarray) -> np.ndarray:
    """The roots in z of F(z⁻¹) = 1 + f₁z⁻¹ + … + fₙz⁻ⁿ: the eigenvalues of the companion matrix
    ``np.roots`` builds, without its checks (f₀ = 1; a zero fₙ is left to ``np.roots``)."""
    if f.size < 2 or f[-1] == 0.0:
        return np.roots(f)
    companion = np.diag(np.ones(f.size - 2), -1)
    companion[0] = -f[1:]  # (−f[1:]/f₀ with f₀ = 1)
    return np.linalg.eigvals(companion)


def _least_squares(phi: np.ndarray, target: np.ndarray) -> np.ndarray:
    """argmin ‖Φθ − target‖ by the normal equations' Cholesky factor (a few columns, thousands of
    rows: a quarter of an SVD's time), by the SVD where ΦᵀΦ is not safely positive definite (the
    factor's diagonal spread, a lower bound of √cond(ΦᵀΦ), beyond 1e5: noise-free data)."""
    # (LAPACK's potrf and potrs called as cho_factor and cho_solve call them, without their checks:
    # the same numbers, in half the time of a call this small)
    factor, info = lapack.dpotrf(phi.T @ phi, lower=0, clean=0, overwrite_a=1)
    if info != 0:
        return np.linalg.lstsq(phi, target, rcond=None)[0]
    diag = np.abs(np.diag(factor))
    if not diag.min() > 1e-5 * diag.max():
        return np.linalg.lstsq(phi, target, rcond=None)[0]
    return lapack.dpotrs(factor, phi.T @ target, lower=0)[0]


def _fit(u: np.ndarray, y: np.ndarray, n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """θ̂ of the OE(n, d) model minimising Σ (y − q^{-d}B/F u)², and its Jacobian."""
    theta0 = _start(u, y, n, d)

    def residual(th):
        e = y - _simulate(th, n, d, u)
        return np.where(np.isfinite(e), e, 1e6)

    sol = optimize.least_squares(residual, theta0, method="lm", max_nfev=200 * (2 * n + 1))
    return sol.x, sol.jac


def _delay_estimate(u: np.ndarray, y: np.ndarray, max_lag: int) -> int:
    """The input delay from an FIR fit (the Wiener–Hopf equations R_uu h = r_uy, Toeplitz): the
    first lag whose coefficient passes a fifth of the largest."""
    n = u.size
    uc, yc = u - u.mean(), y - y.mean()
    f_u, f_y = np.fft.rfft(uc, 2 * n), np.fft.rfft(yc, 2 * n)
    r_uu = np.fft.irfft(f_u * np.conj(f_u), 2 * n)[:max_lag]
    r_uy = np.fft.irfft(f_y * np.conj(f_u), 2 * n)[:max_lag]
    r_uu[0] *= 1 + 1e-9  # (a constant input's matrix is singular)
    h = solve_toeplitz(r_uu, r_uy)
    return int(np.argmax(np.abs(h) >= 0.2 * np.max(np.abs(h))))


def fit_oe(u: np.ndarray, y: np.ndarray, ts: float, key: str = "data") -> OEModel:
    """The OE model of order and delay chosen on held-out data (see the module doc).

    The delay is searched, not only taken from the FIR estimate: a second-order model's held-out
    error (three Steiglitz–McBride iterations) over a grid of delays up to a tenth of the fitting
    part (at most 200 samples) and the FIR estimate ± 1, refined twice about the best; the orders
    are then tried at the FIR estimate and at delays from three samples below the best (first
    order: one) to one above (the scan's second-order model stands in for lags of the plant with
    delay, which a higher order models as lags). Delays whose model of the chosen order has a
    held-out error within the error's own noise (a relative 2 √(2/N) over N held-out samples) of
    the chosen one's are reported as ``rival_delays``.
    """
    u, y = np.asarray(u, float), np.asarray(y, float)
    if u.size < 100:
        raise DataError(key, f"{u.size} samples are too few for an output-error model")
    if np.std(u) == 0:
        raise DataError(key, "the input u is constant: data is not persistently exciting")
    cut = int((1 - HOLDOUT) * u.size)
    max_lag = int(min(200, cut // 10))
    d0 = _delay_estimate(u[:cut], y[:cut], max_lag)
    # the held-out error relative to the record's own variation (a step record's held-out end is
    # steady: its own variance would be the noise's, and a model that predicts it looks poor)
    scale = float(np.var(y) * (u.size - cut)) or 1.0
    scores: dict[tuple[int, int], float] = {}
    fits: dict[tuple[int, int], np.ndarray] = {}
    quick: dict[int, float] = {}

    started: dict[tuple[int, int], tuple[int, np.ndarray]] = {}  # (the scan's estimates, continued by score)

    def held_out(n: int, d: int, iterations: int) -> tuple[float, np.ndarray | None]:
        done, th = started.get((n, d), (0, None))
        if done > iterations:  # (an estimate further along than asked for: start afresh)
            done, th = 0, None
        try:  # (candidates are scored on the Steiglitz-McBride estimate; the chosen one is refined)
            th = _start(u[:cut], y[:cut], n, d, iterations - done, th)
        except (np.linalg.LinAlgError, ValueError):
            return np.inf, None
        started[(n, d)] = (iterations, th)
        if not schur_stable(np.concatenate([[1.0], th[n:]])):
            return np.inf, None  # an unstable model of a stable experiment's plant
        e = y[cut:] - _simulate(th, n, d, u)[cut:]
        return float(e @ e) / scale, th

    def score(n: int, d: int) -> float:
        if (n, d) not in scores:
            scores[(n, d)], th = held_out(n, d, 8)
            if th is not None:
                fits[(n, d)] = th
        return scores[(n, d)]

    def scan(d: int) -> float:  # (the delay search: a second-order model, three iterations)
        if d not in quick:
            quick[d] = held_out(2, d, 3)[0]
        return quick[d]

    step = max(1, max_lag // 10)
    best_d = min(sorted({*range(0, max_lag + 1, step), max(0, d0 - 1), d0, d0 + 1}), key=scan)
    for width, stride in ((step, max(1, step // 4)), (max(1, step // 4), 1)):  # (coarse to fine)
        best_d = min(range(max(0, best_d - width), best_d + width + 1, stride), key=scan)
    for n in ORDERS:  # (the scan's delay stands in for lags that a higher order models: try shorter ones)
        for d in sorted({*range(max(0, best_d - (3 if n > 1 else 1)), best_d + 2), d0}):
            score(n, d)
    finite = {k: v for k, v in scores.items() if np.isfinite(v)}
    if not finite:
        raise DataError(key, "no stable output-error model fits the data")
    best = min(finite.values())
    n, d = min((k for k, v in finite.items() if v <= 1.05 * best + 1e-12), key=lambda k: (k[0], finite[k]))
    theta, jac = _fit(u, y, n, d)
    e = y - _simulate(theta, n, d, u)
    sigma2 = float(e @ e) / max(1, u.size - theta.size)
    cov = sigma2 * np.linalg.pinv(jac.T @ jac)
    vals, vecs = np.linalg.eigh((cov + cov.T) / 2)  # (symmetric and positive semidefinite, to draw from)
    cov = (vecs * np.clip(vals, 0.0, None)) @ vecs.T
    noise = 2 * np.sqrt(2 / max(1, u.size - cut))
    same = {dd for (nn, dd), v in finite.items() if nn == n and v <= (1 + noise) * finite[(n, d)] + 1e-12}
    near = sorted((v, k) for k, v in finite.items() if k != (n, d) and v <= RIVAL * best + 1e-12)
    rivals = tuple(_model(fits[k], k[0], k[1], ts) for _, k in near[:MAX_RIVALS])
    return OEModel(b=theta[:n], f=np.concatenate([[1.0], theta[n:]]), delay=d, ts=ts, cov=cov,
                   sigma=float(np.sqrt(sigma2)), fit_pct=float(100 * (1 - np.sqrt(finite[(n, d)]))), rivals=rivals,
                   rival_delays=tuple(sorted(same - {d})))


def _model(theta: np.ndarray, n: int, d: int, ts: float) -> DiscreteTF:
    return DiscreteTF(np.concatenate([np.zeros(d), theta[:n]]), np.concatenate([[1.0], theta[n:]]), ts)


def excited_band(u: np.ndarray, ts: float, level: float = 1e-3) -> float:
    """The highest frequency (rad/s) where the input's spectrum is within ``level`` of its peak."""
    f, p = signal.welch(u - np.mean(u), fs=1 / ts, nperseg=min(u.size, 1024))
    ok = np.flatnonzero(p >= level * p.max())
    return float(2 * np.pi * f[ok[-1]]) if ok.size else 0.0


def parametric_prediction(data: Experiment, result: TuningResult, seed: Any = None, target: np.ndarray | None = None,
                          theta0: np.ndarray | None = None) -> Prediction:
    """The tuned loop on the OE model of the plant fitted to ``data`` (see the module doc).

    ``target`` (M r on the data's scale) adds the predicted J of the tuned loop on the record's own
    reference, and with the initial controller ``theta0`` of closed-loop data J0's prediction on
    the same model."""
    u, y = data.average()
    model = fit_oe(u, y, data.ts, data.meta.get("source", "data"))
    if not model.fit_pct >= MIN_FIT:
        raise DataError(data.meta.get("source", "data"), f"no output-error model predicts the held-out data (fit "
                                                         f"{model.fit_pct:.0f} % < {MIN_FIT:g} %): the data do not "
                                                         "determine the plant")
    k = result.controller.tf(result.controller_theta)
    n = data.n
    r = np.asarray(data.r, dtype=float)
    warm = starts_warm(r, y)

    def figures(gs: list[DiscreteTF], length: int) -> list[tuple[dict[str, float], np.ndarray, np.ndarray]]:
        found = models_figures(gs, k, length)
        for g, (figs, _, _) in zip(gs, found, strict=True):
            j = window_cost(closed_loop_output(g, k, r, warm), target) if figs.get("closed_loop_stable") else None
            if j is not None:
                figs["J"] = j
        return found

    length = n
    point, yv, uv = figures([model.tf()], length)[0]
    if point.get("closed_loop_stable") and "settling_time_s" not in point:  # (a loop slower than the record)
        length = HORIZON * n
        point, yv, uv = figures([model.tf()], length)[0]
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(model.theta, model.cov, size=DRAWS, method="eigh")
    drawn = [f[0] for f in figures([g for g in (model.tf(th) for th in draws) if g.is_stable()], length)]
    rival = [f[0] for f in figures([g for g in model.rivals if g.is_stable()], length)]
    stable = point.pop("closed_loop_stable", 1.0)
    # the band is of the loops that are stable (an unstable loop's figures are no figures); how many
    # of the models give an unstable loop is said
    samples = [s for s in drawn if s.pop("closed_loop_stable", 0.0)]
    rivals = [s for s in rival if s.pop("closed_loop_stable", 0.0)]
    unstable_models = len(drawn) + len(rival) - len(samples) - len(rivals)
    if theta0 is not None and data.meta.get("loop") == "closed" and target is not None:
        j0 = window_cost(closed_loop_output(model.tf(), result.controller.tf(theta0), r, warm), target)
        if j0 is not None:
            point["J0"] = j0
    bands = bands_from(samples, point)
    for s in rivals:  # the band holds every rival structure's figure
        bands = {key: (min(lo, s.get(key, lo)), max(hi, s.get(key, hi))) for key, (lo, hi) in bands.items()}
    bands.pop("J0", None)
    band = excited_band(u, data.ts)
    unknown = [m for m, w in (("phase_margin_deg", "gain_crossover_rad_s"), ("gain_margin_db", "phase_crossover_rad_s"))
               if point.get(w, 0.0) > band > 0]
    for m in unknown:
        point.pop(m, None)
        point.pop({"phase_margin_deg": "gain_crossover_rad_s", "gain_margin_db": "phase_crossover_rad_s"}[m], None)
    unsure = f" ({unstable_models} more models give an unstable loop{': stability is uncertain' if stable else ''})" \
        if unstable_models else ""
    notes = [f"model: output-error, order {model.order}, delay {model.delay} samples ({model.delay * data.ts:g} s), "
             f"held-out fit {model.fit_pct:.1f} %" + delay_uncertainty(model),
             f"band: {len(samples)} models drawn from the parameter covariance and {len(rivals)} rival "
             "structures" + unsure,
             f"the data excites the plant up to {band / (2 * np.pi):.3g} Hz"]
    if "J" in point:
        notes.append(f"J predicted over the whole record ({n * data.ts:g} s, from "
                     f"{'the level at r(0)' if warm else 'rest'}), J0 on the same model")
    if stable == 0.0:
        notes.insert(0, "predicted unstable: the tuned loop on the fitted model has a pole outside the unit circle")
    if data.meta.get("loop") == "closed":
        notes.append("closed-loop data: the direct fit is biased by noise fed back into u (small at a good "
                     "signal-to-noise ratio)")
    return Prediction(figures=point, bands=bands, unknown=tuple(unknown), step_y=yv, step_u=uv,
                      source="the tuned loop on a low-order output-error model fitted to the data",
                      notes=tuple(notes), stable=bool(stable), cost_window=(0, n) if "J" in point else None)


def delay_uncertainty(model: OEModel) -> str:
    """"; delays 18, 19, 21 samples fit within the noise" when the data cannot tell the delay exactly."""
    delays = sorted({model.delay, *model.rival_delays})
    if len(delays) == 1:
        return ""
    return f"; delays {', '.join(str(d) for d in delays)} samples fit within the noise"

"""The prediction of a tuned 1-DOF loop from arbitrary data: a low-order output-error model.

The plant model is y = q^{-d} B(q⁻¹)/F(q⁻¹) u + e with deg B = deg F − 1 = n − 1 (an output-error
model: the noise enters at the output, unfiltered, as a sensor's does). The fit minimises the
simulation error Σ e² (prediction error method for OE), started from the Steiglitz–McBride
estimate and refined by Gauss–Newton (scipy ``least_squares``). The order n and the delay d are
chosen by the simulation error on held-out data: every candidate (the delay of an FIR fit ± 1)
is fitted on the first ``1 − HOLDOUT`` of the record by Steiglitz–McBride and simulated over the
whole, its error counted on the rest; the
smallest n within 5 % of the best wins (parsimony), then the model is refitted on the whole
record. The band draws parameters from their covariance σ² (JᵀJ)⁻¹. On closed-loop data u is
correlated with the noise through the feedback, which biases a direct fit in proportion to the
noise-to-signal power: small for a well-excited loop, and the band cannot show it.

The model serves only to check a tuned controller; the tuning methods stay model-free.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize, signal

from methods.core.errors import DataError
from methods.core.experiment import Experiment
from methods.core.results import Prediction, TuningResult
from methods.core.transfer import DiscreteTF
from methods.predict.common import bands_from, model_figures

#: Model orders tried, and the share of the record held out to choose among them.
ORDERS = (1, 2, 3, 4)
HOLDOUT = 0.3
#: Parameter draws for the band.
DRAWS = 16
#: The least held-out fit (%) of a model that may predict anything.
MIN_FIT = 30.0
#: A structure whose held-out error is within this factor of the best one's is a rival.
RIVAL = 2.0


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
        100 (1 − ‖e‖/‖y − ȳ‖) on the held-out part, when the order was chosen.
    rivals : tuple of DiscreteTF
        The other structures (order, delay) that fitted the held-out data almost as well
        (``RIVAL``): their spread is the model-structure uncertainty.
    """

    b: np.ndarray
    f: np.ndarray
    delay: int
    ts: float
    cov: np.ndarray
    sigma: float
    fit_pct: float = float("nan")
    rivals: tuple[DiscreteTF, ...] = ()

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
    b, f = theta[:n], np.concatenate([[1.0], theta[n:]])
    return signal.lfilter(np.concatenate([np.zeros(d), b]), f, u)


def _start(u: np.ndarray, y: np.ndarray, n: int, d: int) -> np.ndarray:
    """Steiglitz–McBride: ARX least squares on data filtered by 1/F of the previous fit."""
    ud = np.concatenate([np.zeros(d), u[: u.size - d]])
    f = np.array([1.0])
    rows = np.arange(n, u.size)
    theta = np.zeros(2 * n)
    for _ in range(8):
        uf, yf = signal.lfilter([1.0], f, ud), signal.lfilter([1.0], f, y)
        phi = np.column_stack([uf[rows - i] for i in range(n)] + [-yf[rows - i] for i in range(1, n + 1)])
        theta = np.linalg.lstsq(phi, yf[rows], rcond=None)[0]
        f = np.concatenate([[1.0], theta[n:]])
        roots = np.roots(f)
        if roots.size and np.max(np.abs(roots)) >= 1:  # reflect unstable poles inside before filtering
            f = np.real(np.poly(np.where(np.abs(roots) >= 1, 0.999 / np.conj(roots), roots)))
            theta[n:] = f[1:]
    return theta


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
    from scipy.linalg import solve_toeplitz

    n = u.size
    uc, yc = u - u.mean(), y - y.mean()
    f_u, f_y = np.fft.rfft(uc, 2 * n), np.fft.rfft(yc, 2 * n)
    r_uu = np.fft.irfft(f_u * np.conj(f_u), 2 * n)[:max_lag]
    r_uy = np.fft.irfft(f_y * np.conj(f_u), 2 * n)[:max_lag]
    r_uu[0] *= 1 + 1e-9  # (a constant input's matrix is singular)
    h = solve_toeplitz(r_uu, r_uy)
    return int(np.argmax(np.abs(h) >= 0.2 * np.max(np.abs(h))))


def fit_oe(u: np.ndarray, y: np.ndarray, ts: float, key: str = "data") -> OEModel:
    """The OE model of order and delay chosen on held-out data (see the module doc)."""
    u, y = np.asarray(u, float), np.asarray(y, float)
    if u.size < 100:
        raise DataError(key, f"{u.size} samples are too few for an output-error model")
    if np.std(u) == 0:
        raise DataError(key, "the input u is constant: data is not persistently exciting")
    cut = int((1 - HOLDOUT) * u.size)
    d0 = _delay_estimate(u[:cut], y[:cut], int(min(200, cut // 10)))
    scale = float(np.sum((y[cut:] - y[cut:].mean()) ** 2)) or 1.0
    scores, fits = {}, {}
    for n in ORDERS:
        for d in sorted({max(0, d0 - 1), d0, d0 + 1}):
            try:  # (candidates are scored on the Steiglitz-McBride estimate; the chosen one is refined)
                th = _start(u[:cut], y[:cut], n, d)
            except (np.linalg.LinAlgError, ValueError):
                continue
            f = np.concatenate([[1.0], th[n:]])
            if np.max(np.abs(np.roots(f)), initial=0) >= 1:
                continue  # an unstable model of a stable experiment's plant
            e = y[cut:] - _simulate(th, n, d, u)[cut:]
            scores[(n, d)] = float(e @ e) / scale
            fits[(n, d)] = th
    if not scores:
        raise DataError(key, "no stable output-error model fits the data")
    best = min(scores.values())
    n, d = min((k for k, v in scores.items() if v <= 1.05 * best + 1e-12), key=lambda k: (k[0], scores[k]))
    theta, jac = _fit(u, y, n, d)
    e = y - _simulate(theta, n, d, u)
    sigma2 = float(e @ e) / max(1, u.size - theta.size)
    cov = sigma2 * np.linalg.pinv(jac.T @ jac)
    rivals = tuple(_model(fits[k], k[0], k[1], ts) for k, v in scores.items()
                   if k != (n, d) and v <= RIVAL * best + 1e-12)
    return OEModel(b=theta[:n], f=np.concatenate([[1.0], theta[n:]]), delay=d, ts=ts, cov=cov,
                   sigma=float(np.sqrt(sigma2)), fit_pct=float(100 * (1 - np.sqrt(scores[(n, d)]))), rivals=rivals)


def _model(theta: np.ndarray, n: int, d: int, ts: float) -> DiscreteTF:
    return DiscreteTF(np.concatenate([np.zeros(d), theta[:n]]), np.concatenate([[1.0], theta[n:]]), ts)


def excited_band(u: np.ndarray, ts: float, level: float = 1e-3) -> float:
    """The highest frequency (rad/s) where the input's spectrum is within ``level`` of its peak."""
    f, p = signal.welch(u - np.mean(u), fs=1 / ts, nperseg=min(u.size, 1024))
    ok = np.flatnonzero(p >= level * p.max())
    return float(2 * np.pi * f[ok[-1]]) if ok.size else 0.0


def parametric_prediction(data: Experiment, result: TuningResult, seed: Any = None) -> Prediction:
    """The tuned loop on the OE model of the plant fitted to ``data`` (see the module doc)."""
    u, y = data.average()
    model = fit_oe(u, y, data.ts, data.meta.get("source", "data"))
    if not model.fit_pct >= MIN_FIT:
        raise DataError(data.meta.get("source", "data"), f"no output-error model predicts the held-out data (fit "
                                                         f"{model.fit_pct:.0f} % < {MIN_FIT:g} %): the data do not "
                                                         "determine the plant")
    k = result.controller.tf(result.controller_theta)
    n = data.n
    point, yv, uv = model_figures(model.tf(), k, n)
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(model.theta, model.cov, size=DRAWS, method="eigh")
    samples = []
    for th in draws:
        g = model.tf(th)
        if g.is_stable():
            samples.append(model_figures(g, k, n)[0])
    rivals = [model_figures(g, k, n)[0] for g in model.rivals if g.is_stable()]
    stable = point.pop("closed_loop_stable", 1.0)
    for s in samples + rivals:
        s.pop("closed_loop_stable", None)
    bands = bands_from(samples, point)
    for s in rivals:  # the band holds every rival structure's figure
        bands = {key: (min(lo, s.get(key, lo)), max(hi, s.get(key, hi))) for key, (lo, hi) in bands.items()}
    band = excited_band(u, data.ts)
    unknown = [m for m, w in (("phase_margin_deg", "gain_crossover_rad_s"), ("gain_margin_db", "phase_crossover_rad_s"))
               if point.get(w, 0.0) > band > 0]
    for m in unknown:
        point.pop(m, None)
        point.pop({"phase_margin_deg": "gain_crossover_rad_s", "gain_margin_db": "phase_crossover_rad_s"}[m], None)
    notes = [f"model: output-error, order {model.order}, delay {model.delay} samples ({model.delay * data.ts:g} s), "
             f"held-out fit {model.fit_pct:.1f} %",
             f"band: {len(samples)} models drawn from the parameter covariance and {len(rivals)} rival "
             "structures",
             f"the data excites the plant up to {band / (2 * np.pi):.3g} Hz"]
    if stable == 0.0:
        notes.insert(0, "predicted unstable: the tuned loop on the fitted model has a pole outside the unit circle")
    if data.meta.get("loop") == "closed":
        notes.append("closed-loop data: the direct fit is biased by noise fed back into u (small at a good "
                     "signal-to-noise ratio)")
    return Prediction(figures=point, bands=bands, unknown=tuple(unknown), step_y=yv, step_u=uv,
                      source="the tuned loop on a low-order output-error model fitted to the data",
                      notes=tuple(notes), stable=bool(stable))

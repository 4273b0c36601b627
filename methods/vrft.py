"""Virtual Reference Feedback Tuning (Campi, Lecchini, Savaresi 2002).

Section 2 of the M-VRFT-D paper: from one experiment (u₀, y₀), the virtual reference
r̄ = M⁻¹y₀ gives the virtual error ē = r̄ − y₀, and θ minimises

    J_V(θ) = (1/N) Σ (L u₀(k) − C(z, θ) L ē(k))²,

linear in θ for C = Σ θᵢ βᵢ, so a least-squares problem (or instrumental variables with ē from a
second experiment with independent noise). The data filter L is ``none``, ``m1m`` = M(1 − M),
``optimal`` = (1 − M) M W / √Φ_u with Φ_u from an AR model of u₀ (so 1/√Φ_u = A_u(z)/σ), or any
transfer function.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import signal
from scipy.linalg import solve_toeplitz

from methods.base import OfflineMethod, ReferenceModelMixin
from methods.core import checks
from methods.core.analysis import characteristic_polynomial
from methods.core.bounds import Bounds
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.problem import Problem, Regression, check_excitation
from methods.core.reference import ReferenceModel
from methods.core.results import TuningResult
from methods.core.transfer import DiscreteTF, tf_from_config


def ar_whitening_filter(x: np.ndarray, order: int, ts: float) -> DiscreteTF:
    """A(z⁻¹)/σ with Φ_x ≈ σ²/|A|², by Yule–Walker on the biased autocorrelation of ``x``."""
    n = x.size
    if order < 1 or order >= n // 2:
        raise ConfigError("method.ar_order", f"must lie in [1, {n // 2 - 1}] for {n} samples, got {order}")
    acf = np.array([x[: n - k] @ x[k:] for k in range(order + 1)]) / n
    if acf[0] <= 0:
        raise DataError("data", "the input u is identically zero: data is not persistently exciting")
    a = solve_toeplitz(acf[:order], -acf[1: order + 1])
    a_full = np.concatenate([[1.0], a])
    sigma2 = float(acf @ a_full)
    sigma = np.sqrt(max(sigma2, 1e-300))
    return DiscreteTF(a_full / sigma, [1.0], ts)


def _arx_least_squares(u: np.ndarray, y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    rows = np.arange(n, u.size)
    phi = np.column_stack([-y[rows - i] for i in range(1, n + 1)] + [u[rows - i] for i in range(1, n + 1)])
    coef = np.linalg.lstsq(phi, y[rows], rcond=None)[0]
    return np.concatenate([[1.0], coef[:n]]), np.concatenate([[0.0], coef[n:]])


def arx_model(u: np.ndarray, y: np.ndarray, order: int, ts: float, key: str = "data",
              iterations: int = 20) -> DiscreteTF:
    """The ARX(n, n) model A(z⁻¹) y = B(z⁻¹) u (B with one delay) of the plant from input u to output y.

    Least squares on the ARX equation is biased by output noise, badly so at fast sampling where
    the poles crowd near z = 1. The Steiglitz–McBride iteration refits it on u and y filtered by
    1/Â of the previous fit, which converges to the output-error estimate: consistent under white
    output noise when u is uncorrelated with it. Poles pushed outside the unit circle by an
    iteration are reflected inside before filtering.
    """
    n = int(order)
    if u.size <= 8 * n:
        raise DataError(key, f"{u.size} samples are too few for an ARX({n}, {n}) model")
    names = [f"a{i}" for i in range(1, n + 1)] + [f"b{i}" for i in range(1, n + 1)]
    rows = np.arange(n, u.size)
    check_excitation(np.column_stack([-y[rows - i] for i in range(1, n + 1)] + [u[rows - i] for i in range(1, n + 1)]),
                     names, data_key=key)
    a, b = _arx_least_squares(u, y, n)
    for _ in range(iterations):
        roots = np.roots(a)
        if roots.size and np.max(np.abs(roots)) >= 1:
            roots = np.where(np.abs(roots) >= 1, 1 / np.conj(roots), roots) * 0.999
            a = np.real(np.poly(roots))
        a, b = _arx_least_squares(signal.lfilter([1.0], a, u), signal.lfilter([1.0], a, y), n)
    return DiscreteTF(b, a, ts)


def arx_instrument_output(data: Experiment, controller: LinearController, theta0: np.ndarray | None,
                          order: int) -> np.ndarray:
    """The noise-free output of an ARX model of the plant identified from the record itself: Ĝ u in
    open loop, Ĝ C₀/(1 + Ĝ C₀) r in closed loop (r is uncorrelated with the noise, u is not then)."""
    key = data.meta.get("source", "data")
    u, y = np.asarray(data.u, float), np.asarray(data.y, float)
    if data.meta.get("loop", "closed") == "open":
        return arx_model(u, y, order, data.ts, key).filter(u)
    g = arx_model(u, y, order, data.ts, key)
    if theta0 is None or not np.any(theta0):
        raise ConfigError("method.instrument", "instrument=arx on closed-loop data needs the controller that took "
                                               "it (acquire.initial_params, or plant.initial_params for recorded data)")
    c0 = controller.tf(theta0)
    loop = DiscreteTF(np.convolve(g.b, c0.b), characteristic_polynomial(g, c0), data.ts)
    if not loop.is_stable():
        raise DataError(key, f"instrument=arx: the ARX({order}, {order}) model in the loop with the initial "
                             "controller is unstable; try another method.arx_order")
    return loop.filter(data.r)


def optimal_factor(u: np.ndarray, ts: float, weight: Any = None, ar_order: int = 10) -> DiscreteTF:
    """W/√Φu of the optimal filter L = (1 − M) M W/√Φu, with 1/√Φu = A_u(z)/σ from an AR model of u."""
    factor = ar_whitening_filter(u, int(ar_order), ts)
    if weight is not None:
        factor = factor * tf_from_config(weight, ts, key="method.weight")
    return factor


def data_filter(spec: Any, m: ReferenceModel, u: np.ndarray, ts: float, *, weight: Any = None,
                ar_order: int = 10, key: str = "method.filter") -> DiscreteTF | None:
    """The VRFT data filter L chosen by ``spec`` (None: no filter)."""
    if spec is None or spec == "none":
        return None
    if spec == "m1m":
        return m.tf * m.tf.one_minus()
    if spec == "optimal":
        return m.tf * m.tf.one_minus() * optimal_factor(u, ts, weight, ar_order)
    if isinstance(spec, Mapping):
        return tf_from_config(spec, ts, key=key)
    raise ConfigError(key, f"expected none, m1m, optimal or a transfer function {{num, den}}, got {spec!r}")


class VRFT(ReferenceModelMixin, OfflineMethod):
    """Standard VRFT by least squares or instrumental variables.

    Parameters
    ----------
    reference_model : mapping
        M as ``{num, den}`` (s) or ``{num, den, ts}`` (z), optional ``discretisation`` and
        ``inverse`` (``causal`` | ``noncausal``).
    filter : str or mapping
        The data filter L: ``none``, ``m1m``, ``optimal`` or a transfer function.
    instrument : {"none", "repeat", "arx"}
        ``repeat``: instruments from a second experiment with the same input and independent noise;
        ``arx``: from the same record, the output of an ARX(n, n) model of the plant identified from
        it (driven by u in open loop, by r through the initial controller in closed loop).
    weight : mapping, optional
        Frequency weight W of the ``optimal`` filter.
    ar_order : int
        Order of the AR model of u used to estimate Φ_u for the ``optimal`` filter.
    bounds : mapping, optional
        ``{lb, ub}`` on the controller parameters (bounded least squares); None: the controller's
        own ``controller.bounds``.
    arx_order : int
        n of the ARX(n, n) model of ``instrument=arx``.
    """

    name = "vrft"
    criterion = "J_V = mean((L u - C L e_bar)^2)"

    def __init__(self, reference_model: Mapping[str, Any], filter: Any = "m1m", instrument: str = "none",
                 weight: Mapping[str, Any] | None = None, ar_order: int = 10,
                 bounds: Mapping[str, Any] | None = None, arx_order: int = 4):
        if instrument not in ("none", "repeat", "arx"):
            raise ConfigError("instrument", f"expected none, repeat or arx, got {instrument!r}")
        self.arx_order = checks.whole(arx_order, "arx_order", 1)
        self.reference_model = reference_model
        self.filter = filter
        self.instrument = instrument
        self.weight = weight
        self.ar_order = ar_order
        self.bounds = bounds
        self.requires_instrument = instrument != "none"

    def regression(self, data: Experiment, controller: LinearController,
                   theta0: np.ndarray | None = None) -> Regression:
        """The regression Φθ ≈ L u, with instruments Z or None.

        With L = M(1 − M) (``m1m``, and the ``optimal`` filter that contains it) L ē = (1 − M)² y:
        the filter cancels M⁻¹, which is never formed, so any stable M will do (zeros on or outside
        the unit circle included). Otherwise ē = M⁻¹y − y (r̄ on the grid of
        :mod:`methods.core.reference`), refused where M⁻¹ is unstable.
        """
        m = self.reference(data.ts)
        cancels = self.filter in ("m1m", "optimal")
        n_keep = data.n - (m.delay if cancels else m.lost_samples) + m.delay
        if n_keep <= controller.n_params:
            raise DataError("data", f"{data.n} samples leave {n_keep} after inverting M: too few for "
                                    f"{controller.n_params} parameters")
        u = m.align(data.u, inverse=not cancels)
        if cancels:
            one_minus = m.tf.one_minus()
            virtual = lambda y: (one_minus * one_minus).filter(m.align(y, inverse=False))
            l_filter = m.tf * one_minus  # on u; W/√Φu (the optimal filter) on both sides
            extra = optimal_factor(u, data.ts, self.weight, self.ar_order) if self.filter == "optimal" else None
            if extra is not None:
                l_filter = l_filter * extra
        else:
            hint = "method.filter=m1m (L = M(1 - M))"
            virtual = lambda y: m.virtual_reference(y, cancelled_by=hint) - m.align(y)
            l_filter = extra = data_filter(self.filter, m, u, data.ts, weight=self.weight, ar_order=self.ar_order)
        phi = controller.regressors(virtual(data.y))
        z = None
        if self.instrument == "repeat":
            if data.y_iv is None:
                raise DataError("acquire.iv", "instrument=repeat needs a second experiment (y_iv) in the data")
            z = controller.regressors(virtual(data.y_iv))
        elif self.instrument == "arx":
            z = controller.regressors(virtual(arx_instrument_output(data, controller, theta0, self.arx_order)))
        if l_filter is not None:
            u = l_filter.filter(u)
        if extra is not None:
            phi = extra.filter(phi, axis=0)
            if z is not None:
                z = extra.filter(z, axis=0)
        return Regression(phi, u, z, names=controller.names, data_key=data.meta.get("source", "data"))

    def problem(self, data, controller, theta0) -> Problem:
        """J_V(θ) as a regression: least squares in closed form, or any solver of a batch cost."""
        reg = self.regression(data, controller, theta0)
        bounds = Bounds.from_config(self.bounds, controller.names, key="method.bounds") if self.bounds is not None \
            else controller.bounds
        return Problem(self.name, controller.names, np.asarray(theta0, dtype=float), bounds=bounds, regression=reg,
                       controller=controller)

    def result(self, problem, solution) -> TuningResult:
        return self.tuned(problem, solution, metrics={"J_V": solution.cost})

    def multivariable(self, reference_models) -> Any:
        """The multivariable VRFT (:class:`methods.vrft_mimo.MultivariableVRFT`) with this method's
        filter and M (one per output, from ``reference_models(self.reference_model)``)."""
        from methods.vrft_mimo import FILTERS, MultivariableVRFT

        if self.instrument == "arx":
            raise ConfigError("method.instrument", "instrument=arx is not offered for a multivariable plant: use "
                                                   "method.instrument=repeat (a second experiment) or none")
        if not (isinstance(self.filter, str) and self.filter in FILTERS):
            raise ConfigError("method.filter", f"a multivariable plant takes {' or '.join(FILTERS)}, "
                                               f"got {self.filter!r}")
        return MultivariableVRFT(reference_models(self.reference_model), filter=self.filter,
                                 instrument=self.instrument, bounds=self.bounds)

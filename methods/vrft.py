"""Virtual Reference Feedback Tuning (Campi, Lecchini, Savaresi 2002).

Section 2 of mvrft-d-deadzone-usm.txt: from one experiment (u₀, y₀), the virtual reference
r̄ = M⁻¹y₀ gives the virtual error ē = r̄ − y₀, and θ minimises

    J_V(θ) = (1/N) Σ (L u₀(k) − C(z, θ) L ē(k))²,

linear in θ for C = Σ θᵢ βᵢ, so a least-squares problem (or instrumental variables with ē from a
second experiment with independent noise). The data filter L is ``none``, ``m1m`` = M(1 − M),
``optimal`` = (1 − M) M W / √Φ_u with Φ_u from an AR model of u₀ (so 1/√Φ_u = A_u(z)/σ), or any
transfer function.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np
from scipy.linalg import solve_toeplitz

from methods.base import Method, TuningResult
from methods.controllers import LinearController
from methods.errors import ConfigError, DataError
from methods.optim.base import Bounds
from methods.optim.least_squares import LeastSquares
from methods.reference import ReferenceModel
from methods.transfer import DiscreteTF, tf_from_config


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


def data_filter(spec: Any, m: ReferenceModel, u: np.ndarray, ts: float, *, weight: Any = None,
                ar_order: int = 10, key: str = "method.filter") -> DiscreteTF | None:
    """The VRFT data filter L chosen by ``spec`` (None: no filter)."""
    if spec is None or spec == "none":
        return None
    if spec == "m1m":
        return m.tf * m.tf.one_minus()
    if spec == "optimal":
        l_filter = m.tf * m.tf.one_minus() * ar_whitening_filter(u, int(ar_order), ts)
        if weight is not None:
            l_filter = l_filter * tf_from_config(weight, ts, key="method.weight")
        return l_filter
    if isinstance(spec, Mapping):
        return tf_from_config(spec, ts, key=key)
    raise ConfigError(key, f"expected none, m1m, optimal or a transfer function {{num, den}}, got {spec!r}")


class VRFT(Method):
    """Standard VRFT by least squares or instrumental variables.

    Parameters
    ----------
    reference_model : mapping
        M as ``{num, den}`` (s) or ``{num, den, ts}`` (z), optional ``discretisation`` and
        ``inverse`` (``causal`` | ``noncausal``).
    filter : str or mapping
        The data filter L: ``none``, ``m1m``, ``optimal`` or a transfer function.
    instrument : {"none", "repeat"}
        ``repeat``: instruments from a second experiment with the same input and independent noise.
    weight : mapping, optional
        Frequency weight W of the ``optimal`` filter.
    ar_order : int
        Order of the AR model of u used to estimate Φ_u for the ``optimal`` filter.
    bounds : mapping, optional
        ``{lb, ub}`` on the controller parameters (bounded least squares); None: the controller's
        own ``controller.bounds``.
    prefilter : list, optional
        Prefilter steps run on the data before tuning (see :mod:`pipeline.prefilter`).
    """

    name = "vrft"

    def __init__(self, reference_model: Mapping[str, Any], filter: Any = "none", instrument: str = "none",
                 weight: Mapping[str, Any] | None = None, ar_order: int = 10,
                 bounds: Mapping[str, Any] | None = None, prefilter: Any = None):
        if instrument not in ("none", "repeat"):
            raise ConfigError("instrument", f"expected none or repeat, got {instrument!r}")
        self.reference_model = reference_model
        self.filter = filter
        self.instrument = instrument
        self.weight = weight
        self.ar_order = ar_order
        self.bounds = bounds
        self.prefilter = list(prefilter or [])
        self.requires_instrument = instrument != "none"

    def reference(self, ts: float) -> ReferenceModel:
        return ReferenceModel.from_config(self.reference_model, ts)

    def reference_tf(self, ts: float) -> DiscreteTF:
        return self.reference(ts).tf

    def regression(self, data, controller: LinearController) -> dict[str, np.ndarray]:
        """Regressor Φ (N', n), target L u (N',), instruments Z or None, and the signals behind them."""
        m = self.reference(data.ts)
        n_keep = data.n - m.lost_samples + m.delay
        if n_keep <= controller.n_params:
            raise DataError("data", f"{data.n} samples leave {n_keep} after inverting M: too few for "
                                    f"{controller.n_params} parameters")
        # Grid k = -d ... N-1-d: the plant is at rest before time 0 (see methods.reference).
        r_bar = m.virtual_reference(data.y)
        e_bar = r_bar - m.align(data.y)
        u = m.align(data.u)
        phi = controller.regressors(e_bar)
        l_filter = data_filter(self.filter, m, u, data.ts, weight=self.weight, ar_order=self.ar_order)
        z = None
        if self.instrument == "repeat":
            if data.y_iv is None:
                raise DataError("acquire.iv", "instrument=repeat needs a second experiment (y_iv) in the data")
            z = controller.regressors(m.virtual_reference(data.y_iv) - m.align(data.y_iv))
        if l_filter is not None:
            u = l_filter.filter(u)
            phi = l_filter.filter(phi, axis=0)
            if z is not None:
                z = l_filter.filter(z, axis=0)
        return {"phi": phi, "target": u, "instruments": z, "r_bar": r_bar, "e_bar": e_bar}

    def tune(self, data, controller, optimiser, theta0, progress=None) -> TuningResult:
        """Least squares in closed form, or J_V minimised by a population optimiser within bounds."""
        t0 = time.perf_counter()
        reg = self.regression(data, controller)
        bounds = Bounds.from_config(self.bounds, controller.names, key="method.bounds") if self.bounds is not None \
            else controller.bounds
        data_key = data.meta.get("source", "data")
        if isinstance(optimiser, LeastSquares):
            res = optimiser.solve(reg["phi"], reg["target"], controller.names, instruments=reg["instruments"],
                                  bounds=bounds, progress=progress, data_key=data_key)
        else:
            if reg["instruments"] is not None:
                raise ConfigError("method.instrument", "instrumental variables need optimiser=least_squares")
            LeastSquares().check_excitation(reg["phi"], controller.names, data_key)
            res = optimiser.minimize(self.batch_cost(reg["phi"], reg["target"]), np.asarray(theta0, dtype=float),
                                     bounds, progress=progress)
        elapsed = time.perf_counter() - t0
        return TuningResult(method=self.name, controller=controller, theta=res.x, names=controller.names,
                            cost=res.cost, history=res.history, n_evals=res.n_evals, tune_time_s=elapsed,
                            metrics={"J_V": res.cost},
                            extras={"r_bar": reg["r_bar"], "e_bar": reg["e_bar"], "message": res.message})

    @staticmethod
    def batch_cost(phi: np.ndarray, target: np.ndarray):
        """J_V(θ) = ‖t − Φθ‖²/N for a population Θ (P, n), from the normal-equation terms."""
        n = target.size
        g, h, c = phi.T @ phi, phi.T @ target, float(target @ target)

        def cost(theta: np.ndarray) -> np.ndarray:
            theta = np.atleast_2d(theta)
            return (c - 2 * theta @ h + np.einsum("pi,ij,pj->p", theta, g, theta)) / n

        return cost

"""Modified VRFT (control-error criterion) and its dead-zone-compensated form (mvrft-d-deadzone-usm.txt).

Section 2, the modified VRFT (``method=mvrft``):

    J_MV(θ) = (1/N) Σ (e₀(θ, k) − ē(k))²,   e₀(θ) = C⁻¹(z, θ) u₀,   ē = r̄ − y₀,   r̄ = M⁻¹ y₀.

Section 4, eq (2), with dead-zone compensation (``method=mvrft_d``), x = [θᵀ, a]ᵀ:

    J_MVD(x) = (1/N) Σ (C⁻¹(z, θ) D_a(u₀(k)) − ē(k))²;

the tuned controller is the PID followed by the compensator D̂_a. Section 4's standard criterion
with the compensator (``method=vrft_d``), which the paper shows does not work because D̂_a never
outputs values in [−a, a]:

    J_VD(x) = (1/N) Σ (u₀(k) − D̂_a(C(z, θ) ē(k)))².

All three are non-convex and minimised by a population optimiser (CMA-ES in the paper) on a batch
cost: one call evaluates a whole population. A candidate whose C⁻¹ is unstable (zeros of C outside
the unit circle) gets a finite penalty. The optional data filter F of section 3 (``method.filter``)
is applied to u₀ (after the dead zone) and y₀ before r̄ is formed: ``m`` (F = M) turns ē into
(1 − M) y₀, which removes M⁻¹'s amplification of encoder noise.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np
from scipy import signal

from methods.base import Method, TuningResult
from methods.controllers import LinearController
from methods.deadzone import DeadZoneCompensator, compensate, dead_zone
from methods.errors import ConfigError, DataError
from methods.optim.base import PENALTY, Bounds, interval
from methods.optim.least_squares import LeastSquares
from methods.reference import ReferenceModel
from methods.transfer import DiscreteTF, tf_from_config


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


def inverse_responses(controller: LinearController, theta: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C⁻¹(z, θ) x for each row θ of a population; rows whose C⁻¹ is unstable are NaN.

    ``x`` is one signal (N,) or one signal per candidate (P, N). Returns (responses (P, N), ok (P,)).
    """
    theta = np.atleast_2d(theta)
    nums = controller.numerators(theta)
    ok = stable_polynomials(nums)
    den = controller.denominator
    x = np.broadcast_to(x, (theta.shape[0], x.shape[-1]))
    out = np.full(x.shape, np.nan)
    with np.errstate(all="ignore"):
        for i in np.flatnonzero(ok):
            out[i] = signal.lfilter(den, nums[i], x[i])
    return out, ok


class _CriterionMethod(Method):
    """Shared set-up of the three criteria: M, the filter F, bounds, r̄ and ē on the data grid."""

    name = "criterion"
    dead_zone = False

    def __init__(self, reference_model: Mapping[str, Any], filter: Any = "none", bounds: Mapping[str, Any] | None = None,
                 a0: float = 10.0, a_bounds: Any = (0.0, 90.0), prefilter: Any = None):
        self.reference_model = reference_model
        self.filter = filter
        self.bounds = bounds
        self.a0 = float(a0)
        self.a_bounds = a_bounds
        self.prefilter = list(prefilter or [])

    def reference(self, ts: float) -> ReferenceModel:
        return ReferenceModel.from_config(self.reference_model, ts)

    def reference_tf(self, ts: float) -> DiscreteTF:
        return self.reference(ts).tf

    def data_filter(self, m: ReferenceModel, ts: float) -> DiscreteTF | None:
        spec = self.filter
        if spec is None or spec == "none":
            return None
        if spec == "m":
            return m.tf
        if isinstance(spec, Mapping):
            return tf_from_config(spec, ts, key="method.filter")
        raise ConfigError("method.filter", f"expected none, m or a transfer function {{num, den}}, got {spec!r}")

    def resolve_bounds(self, controller: LinearController) -> Bounds | None:
        """``method.bounds`` on all of x, else the controller's gain box (plus ``method.a_bounds`` for a)."""
        names = self.names(controller)
        if self.bounds is not None:
            return Bounds.from_config(self.bounds, names, key="method.bounds")
        box = controller.bounds
        if box is None:
            return None
        if not self.dead_zone:
            return box
        lo, hi = interval(self.a_bounds, "method.a_bounds", "[lo, hi] in degrees")
        return Bounds(np.append(box.lb, lo), np.append(box.ub, hi))

    def names(self, controller: LinearController) -> tuple[str, ...]:
        return controller.names + (("a",) if self.dead_zone else ())

    def x0(self, controller: LinearController, theta0: np.ndarray) -> np.ndarray:
        return np.concatenate([theta0, [self.a0]]) if self.dead_zone else np.asarray(theta0, dtype=float)

    def signals(self, data, controller: LinearController) -> dict[str, Any]:
        """u₀ and ē on the grid of r̄ (see :mod:`methods.reference`), with the filter F."""
        m = self.reference(data.ts)
        f = self.data_filter(m, data.ts)
        y = data.y if f is None else f.filter(data.y)
        r_bar = m.virtual_reference(y)
        e_bar = r_bar - m.align(y)
        if r_bar.size <= controller.n_params + 1:
            raise DataError("data", f"{data.n} samples are too few for {controller.n_params} parameters")
        if not np.any(np.abs(data.u) > 0):
            raise DataError(data.meta.get("source", "data"), "the input u is identically zero: nothing to tune from")
        return {"m": m, "f": f, "u": m.align(data.u), "y": m.align(y), "e_bar": e_bar, "r_bar": r_bar}

    def batch_cost(self, sig: Mapping[str, Any], controller: LinearController):  # pragma: no cover - abstract
        raise NotImplementedError

    def inverse_of_input(self, x: np.ndarray, u: np.ndarray, controller: LinearController,
                         f: DiscreteTF | None = None) -> tuple[np.ndarray, np.ndarray]:
        """C⁻¹(θ) F D_a(u) for each candidate row x = [θ, (a)], and which rows have a stable C⁻¹.

        The dead zone is applied only by the dead-zone forms; F (if any) after it.
        """
        n_theta = controller.n_params
        if self.dead_zone:
            w = dead_zone(u[None, :], x[:, n_theta:n_theta + 1])  # D_a(u₀), one row per candidate (eq 2)
            if f is not None:
                w = f.filter(w, axis=-1)
        else:
            w = u if f is None else f.filter(u)
        return inverse_responses(controller, x[:, :n_theta], w)

    def tune(self, data, controller, optimiser, theta0, progress=None) -> TuningResult:
        t0 = time.perf_counter()
        if isinstance(optimiser, LeastSquares):
            raise ConfigError("optimiser", f"{self.name} is not linear in its parameters; use a population "
                                           "optimiser (optimiser=cmaes)")
        names = self.names(controller)
        bounds = self.resolve_bounds(controller)
        if self.dead_zone and bounds is not None and bounds.lb[-1] < 0:
            raise ConfigError("method.a_bounds" if self.bounds is None else "method.bounds.lb",
                              f"the dead-zone bound must be non-negative, got a >= {bounds.lb[-1]}")
        x0 = self.x0(controller, theta0)
        optimiser.check_start(x0, bounds, key="acquire.initial_params" if not self.dead_zone else "method.a0 / acquire.initial_params")
        sig = self.signals(data, controller)
        cost = self.batch_cost(sig, controller)
        res = optimiser.minimize(cost, x0, bounds, progress=progress)
        if res.cost >= PENALTY:
            raise DataError("method", "every candidate had an unstable C^-1 or a non-finite cost")
        elapsed = time.perf_counter() - t0
        theta = np.asarray(res.x, dtype=float)
        extras: dict[str, Any] = {"e_bar": sig["e_bar"], "r_bar": sig["r_bar"], "message": res.message,
                                  "n_iter": res.n_iter}
        metrics = {f"J_{self.name}": float(res.cost), "n_evals": float(res.n_evals), "n_iter": float(res.n_iter)}
        if self.dead_zone:
            extras["compensator"] = DeadZoneCompensator(float(theta[-1]))
            metrics["a_hat"] = float(theta[-1])
        return TuningResult(method=self.name, controller=controller, theta=theta, names=names, cost=float(res.cost),
                            history=res.history, n_evals=res.n_evals, tune_time_s=elapsed, metrics=metrics,
                            extras=extras)


class ModifiedVRFT(_CriterionMethod):
    """M-VRFT: minimise J_MV(θ) = mean((C⁻¹(θ) u₀ − ē)²) (section 2).

    Parameters
    ----------
    reference_model : mapping
        M as a transfer function (see :mod:`methods.reference`).
    filter : {"none", "m"} or mapping
        The data filter F applied to u₀ and y₀.
    bounds : mapping
        ``{lb, ub}`` on the parameters (θ, then a for the dead-zone form).
    a0 : float
        Initial dead-zone estimate (dead-zone form only).
    a_bounds : [lo, hi]
        Bounds on a used with the controller's gain box when ``bounds`` is None.
    """

    name = "mvrft"

    def batch_cost(self, sig, controller):
        u, e_bar, f = sig["u"], sig["e_bar"], sig["f"]
        if f is not None and not self.dead_zone:
            u, f = f.filter(u), None  # the filtered input is the same for every candidate

        def cost(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            e_hat, ok = self.inverse_of_input(x, u, controller, f)  # ê = C⁻¹(θ) D_a(u₀)
            with np.errstate(all="ignore"):
                j = np.mean((e_hat - e_bar) ** 2, axis=1)
            return np.where(ok & np.isfinite(j), j, PENALTY)

        return cost


class ModifiedVRFTD(ModifiedVRFT):
    """M-VRFT-D: minimise J_MVD([θ, a]) of eq (2); the result carries the compensator D̂_a."""

    name = "mvrft_d"
    dead_zone = True


class VRFTD(_CriterionMethod):
    """VRFT with dead-zone compensation, J_VD([θ, a]) = mean((u₀ − D̂_a(C(θ) ē))²) (section 4)."""

    name = "vrft_d"
    dead_zone = True

    def batch_cost(self, sig, controller):
        u, e_bar, f = sig["u"], sig["e_bar"], sig["f"]
        target = u if f is None else f.filter(u)
        phi = controller.regressors(e_bar)  # (N, n): C(θ) ē = Φ θ for every θ at once
        n_theta = controller.n_params

        def cost(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            c_e = x[:, :n_theta] @ phi.T  # (P, N)
            u_hat = compensate(c_e, x[:, n_theta:n_theta + 1])
            if f is not None:
                u_hat = f.filter(u_hat, axis=-1)
            return np.mean((target[None, :] - u_hat) ** 2, axis=1)

        return cost

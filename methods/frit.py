"""Fictitious Reference Iterative Tuning (section II of frit-rls-online-tuning.txt), offline.

FRIT (``method=frit``): from one closed-loop experiment (u₀, y₀), the fictitious reference

    r̃(θ, k) = C(z, θ)⁻¹ u₀(k) + y₀(k)

is the reference that would have produced (u₀, y₀) with C(θ) in the loop, and θ minimises

    J(θ) = Σₖ (y₀(k) − M(z) r̃(θ, k))²,

non-convex in θ: a population optimiser (CMA-ES) on a batch cost.

FRIT by least squares (``method=frit_ls``), eq (1): assuming J(θ) = 0 gives
C(θ)(1 − M)y₀ = M u₀, so ê(k) = C(z, θ)(1 − M(z))y₀(k) − M(z)u₀(k) is linear in θ and
Ĵ(θ) = Σ ê(k)² is minimised in closed form (the criterion the online FRIT-RLS recurses on).

FRIT with dead-zone compensation (``method=frit_d``; reference [7] of the FRIT-RLS paper, [8] of
the M-VRFT-D paper): x = [θ, a], r̃(x) = C(θ)⁻¹ D_a(u₀) + y₀, the counterpart of M-VRFT-D; the tuned
controller is the PID followed by D̂_a.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from methods.base import TuningResult
from methods.controllers import LinearController
from methods.errors import ConfigError, DataError
from methods.mvrft import _CriterionMethod
from methods.optim.base import PENALTY, Bounds
from methods.optim.least_squares import LeastSquares


class FRIT(_CriterionMethod):
    """FRIT: minimise J(θ) = Σ (y₀ − M r̃(θ))², r̃ = C⁻¹(θ)u₀ + y₀ (section II).

    Parameters are those of :class:`methods.mvrft.ModifiedVRFT` (``filter`` is not used).
    """

    name = "frit"

    def signals(self, data, controller: LinearController) -> dict[str, Any]:
        m = self.reference(data.ts)
        if data.n <= controller.n_params + 1:
            raise DataError("data", f"{data.n} samples are too few for {controller.n_params} parameters")
        if not np.any(np.abs(data.u) > 0):
            raise DataError(data.meta.get("source", "data"), "the input u is identically zero: nothing to tune from")
        return {"m": m, "u": np.asarray(data.u, float), "y": np.asarray(data.y, float),
                "e_bar": np.zeros(0), "r_bar": np.zeros(0)}

    def batch_cost(self, sig, controller):
        m, u, y = sig["m"].tf, sig["u"], sig["y"]

        def cost(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            c_inv_u, ok = self.inverse_of_input(x, u, controller)  # C⁻¹(θ) D_a(u₀)
            with np.errstate(all="ignore"):
                r_tilde = c_inv_u + y[None, :]  # fictitious reference
                j = np.sum((y[None, :] - m.filter(r_tilde, axis=-1)) ** 2, axis=1)
            return np.where(ok & np.isfinite(j), j, PENALTY)

        return cost


class FRITD(FRIT):
    """FRIT with dead-zone compensation: x = [θ, a], r̃ = C⁻¹(θ) D_a(u₀) + y₀."""

    name = "frit_d"
    dead_zone = True


class FRITLS(FRIT):
    """FRIT in its least-squares form, eq (1): minimise Σ (C(θ)(1 − M)y₀ − M u₀)²."""

    name = "frit_ls"

    def regression(self, data, controller: LinearController) -> tuple[np.ndarray, np.ndarray]:
        m = self.reference(data.ts).tf
        phi = controller.regressors(m.one_minus().filter(np.asarray(data.y, float)))  # C(θ)(1 − M)y₀ = Φθ
        return phi, m.filter(np.asarray(data.u, float))  # target M u₀

    def tune(self, data, controller, optimiser, theta0, progress=None) -> TuningResult:
        t0 = time.perf_counter()
        phi, target = self.regression(data, controller)
        bounds = Bounds.from_config(self.bounds, controller.names, key="method.bounds") if self.bounds is not None \
            else controller.bounds
        if not isinstance(optimiser, LeastSquares):
            raise ConfigError("optimiser", "frit_ls is solved in closed form; use optimiser=least_squares")
        res = optimiser.solve(phi, target, controller.names, bounds=bounds, progress=progress,
                              data_key=data.meta.get("source", "data"))
        j_hat = float(res.cost * target.size)
        return TuningResult(method=self.name, controller=controller, theta=res.x, names=controller.names,
                            cost=j_hat, history=res.history, n_evals=res.n_evals,
                            tune_time_s=time.perf_counter() - t0, metrics={"J_hat": j_hat},
                            extras={"message": res.message})

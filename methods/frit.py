"""Fictitious Reference Iterative Tuning (section II of the FRIT-RLS paper), offline.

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

from collections.abc import Mapping
from typing import Any

import numpy as np

from methods.core.bounds import Bounds
from methods.core.controllers import LinearController
from methods.core.errors import DataError
from methods.core.problem import PENALTY, Problem, Regression
from methods.core.results import TuningResult
from methods.criterion import CriterionMethod, Signals


class FRIT(CriterionMethod):
    """FRIT: minimise J(θ) = Σ (y₀ − M r̃(θ))², r̃ = C⁻¹(θ)u₀ + y₀ (section II).

    Parameters
    ----------
    reference_model : mapping
        M as a transfer function (see :mod:`methods.core.reference`).
    bounds : mapping, optional
        ``{lb, ub}`` on the parameters; None: the controller's gain box (``controller.bounds``).
    """

    name = "frit"
    criterion = "J = sum((y0 - M r~)^2), r~ = C^-1 u0 + y0"

    def __init__(self, reference_model: Mapping[str, Any], bounds: Mapping[str, Any] | None = None):
        super().__init__(reference_model, bounds)

    def signals(self, data, controller: LinearController) -> Signals:
        m = self.reference(data.ts)
        if data.n <= controller.n_params + 1:
            raise DataError("data", f"{data.n} samples are too few for {controller.n_params} parameters")
        if not np.any(np.abs(data.u) > 0):
            raise DataError(data.meta.get("source", "data"), "the input u is identically zero: nothing to tune from")
        return Signals(m=m, f=None, u=np.asarray(data.u, float), y=np.asarray(data.y, float),
                       e_bar=np.zeros(0), r_bar=np.zeros(0))

    def batch_cost(self, sig, controller):
        m, u, y = sig.m.tf, sig.u, sig.y

        def cost(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            c_inv_u, ok = self.inverse_of_input(x, u, controller)  # C⁻¹(θ) D_a(u₀)
            with np.errstate(all="ignore"):
                r_tilde = c_inv_u + y[None, :]  # fictitious reference
                j = np.sum((y[None, :] - m.filter(r_tilde, axis=-1)) ** 2, axis=1)
            return np.where(ok & np.isfinite(j), j, PENALTY)

        return cost


class FRITD(FRIT):
    """FRIT with dead-zone compensation: x = [θ, a], r̃ = C⁻¹(θ) D_a(u₀) + y₀.

    Parameters are those of :class:`FRIT`, and ``a0`` (the initial dead-zone estimate) and
    ``a_bounds`` (its bounds with the controller's gain box) of :class:`methods.mvrft.ModifiedVRFTD`.
    """

    name = "frit_d"
    dead_zone = True
    criterion = "J = sum((y0 - M r~)^2), r~ = C^-1 D_a(u0) + y0"

    def __init__(self, reference_model: Mapping[str, Any], bounds: Mapping[str, Any] | None = None,
                 a0: float = 10.0, a_bounds: Any = (0.0, 90.0)):
        CriterionMethod.__init__(self, reference_model, bounds, a0, a_bounds)


class FRITLS(FRIT):
    """FRIT in its least-squares form, eq (1): minimise Σ (C(θ)(1 − M)y₀ − M u₀)²."""

    name = "frit_ls"
    criterion = "J_hat = sum((C (1 - M) y0 - M u0)^2)"

    def regression(self, data, controller: LinearController) -> Regression:
        m = self.reference(data.ts).tf
        phi = controller.regressors(m.one_minus().filter(np.asarray(data.y, float)))  # C(θ)(1 − M)y₀ = Φθ
        return Regression(phi, m.filter(np.asarray(data.u, float)), names=controller.names,  # target M u₀
                          data_key=data.meta.get("source", "data"))

    def problem(self, data, controller, theta0) -> Problem:
        bounds = Bounds.from_config(self.bounds, controller.names, key="method.bounds") if self.bounds is not None \
            else controller.bounds
        return Problem(self.name, controller.names, np.asarray(theta0, dtype=float), bounds=bounds,
                       regression=self.regression(data, controller), controller=controller)

    def result(self, problem, solution) -> TuningResult:
        j_hat = float(solution.cost * problem.regression.target.size)  # Ĵ is a sum, the solver's cost a mean
        return self.tuned(problem, solution, cost=j_hat, metrics={"J_hat": j_hat})

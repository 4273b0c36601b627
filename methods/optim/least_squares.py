"""Linear least squares (and instrumental variables) for criteria linear in θ.

Solves min_θ ‖t − Φθ‖² (``numpy.linalg.lstsq``), or with box bounds by ``scipy.optimize.lsq_linear``,
or with instruments Z the IV estimate θ = (ZᵀΦ)⁻¹ Zᵀt. A regressor whose columns are (numerically)
dependent means the data is not persistently exciting for the controller class: that is an error,
not a silently arbitrary θ. A problem without a regression (a criterion not linear in θ) is
refused.
"""

from __future__ import annotations

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError, DataError
from methods.core.problem import Problem, check_excitation
from methods.optim.base import OptimResult, Progress, Solver


class LeastSquares(Solver):
    """Closed-form least squares.

    Parameters
    ----------
    rcond : float
        Smallest accepted ratio of the smallest to the largest singular value of Φ (column-scaled);
        below it the data is declared not persistently exciting.
    """

    name = "least_squares"
    uses_start = False

    def __init__(self, rcond: float = 1e-8):
        super().__init__(0)
        self.rcond = checks.number(rcond, "rcond", 0, 1, open_low=True)

    def _solve(self, problem: Problem, progress: Progress | None) -> OptimResult:
        reg = problem.regression
        if reg is None:
            raise ConfigError("optimiser", "least_squares solves criteria linear in the parameters; "
                                           f"{problem.method}'s "
                                           "is not: use a population optimiser (optimiser=cmaes or pso)")
        phi, target, z, bounds = reg.phi, reg.target, reg.instruments, problem.bounds
        names, key = problem.names, reg.data_key
        check_excitation(phi, names, self.rcond, key)
        bounded = bounds is not None and bounds.active
        if z is not None:
            if bounded:
                raise ConfigError("method.bounds", "bounds are not supported with instrumental variables")
            check_excitation(z, names, self.rcond, key)
            a = z.T @ phi
            s = np.linalg.svd(a, compute_uv=False)
            if s[-1] < self.rcond * s[0]:
                raise DataError(key, "instruments are uncorrelated with the regressors (Z'Phi is singular)")
            theta = np.linalg.solve(a, z.T @ target)
            message = "instrumental variables"
        elif bounded:
            from scipy.optimize import lsq_linear

            res = lsq_linear(phi, target, bounds=(bounds.lb, bounds.ub), method="bvls")
            theta, message = res.x, f"bounded least squares: {res.message}"
        else:
            theta = np.linalg.lstsq(phi, target, rcond=None)[0]
            message = "least squares"
        residual = target - phi @ theta
        cost = float(residual @ residual / target.size)
        if progress is not None:
            progress(1, cost)
        return OptimResult(x=theta, cost=cost, n_evals=1, history=np.array([cost]), n_iter=1, message=message)

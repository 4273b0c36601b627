"""Linear least squares (and instrumental variables) for criteria linear in θ.

Solves min_θ ‖t − Φθ‖² (``numpy.linalg.lstsq``), or with box bounds by ``scipy.optimize.lsq_linear``,
or with instruments Z the IV estimate θ = (ZᵀΦ)⁻¹ Zᵀt. A regressor whose columns are (numerically)
dependent means the data is not persistently exciting for the controller class: that is an error,
not a silently arbitrary θ.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from methods.errors import ConfigError, DataError
from methods.optim.base import Bounds, OptimResult, Optimiser, Progress


class LeastSquares(Optimiser):
    """Closed-form least squares.

    Parameters
    ----------
    rcond : float
        Smallest accepted ratio of the smallest to the largest singular value of Φ (column-scaled);
        below it the data is declared not persistently exciting.
    seed : int
        Unused (least squares is deterministic); kept so every optimiser takes a seed.
    """

    name = "least_squares"

    def __init__(self, rcond: float = 1e-8, seed: int = 0):
        super().__init__(seed)
        if not 0 < rcond < 1:
            raise ConfigError("rcond", f"must lie in (0, 1), got {rcond}")
        self.rcond = float(rcond)

    def minimize(self, cost, x0, bounds, progress=None):
        raise ConfigError("optimiser", "least_squares solves criteria linear in the parameters only; "
                                       "this method needs a population optimiser (optimiser=cmaes)")

    def check_excitation(self, phi: np.ndarray, names: Sequence[str], data_key: str = "data") -> None:
        """Raise :class:`DataError` if the columns of Φ are dependent."""
        norms = np.linalg.norm(phi, axis=0)
        dead = [names[i] for i in np.flatnonzero(norms == 0)]
        if dead:
            raise DataError(data_key, f"data is not persistently exciting: the regressor of {', '.join(dead)} is zero")
        s = np.linalg.svd(phi / norms, compute_uv=False)
        if s[-1] < self.rcond * s[0]:
            _, _, vt = np.linalg.svd(phi / norms, full_matrices=False)
            v = vt[-1]
            involved = [names[i] for i in np.flatnonzero(np.abs(v) > 0.1)]
            raise DataError(data_key, f"data is not persistently exciting for the controller class: "
                                      f"regressors of {', '.join(involved)} are linearly dependent "
                                      f"(singular value ratio {s[-1] / s[0]:.1e} < {self.rcond:g})")

    def solve(self, phi: np.ndarray, target: np.ndarray, names: Sequence[str], *,
              instruments: np.ndarray | None = None, bounds: Bounds | None = None,
              progress: Progress | None = None, data_key: str = "data") -> OptimResult:
        """Minimise ‖target − Φθ‖² (or the IV equation) for θ.

        Parameters
        ----------
        phi : ndarray, shape (N, n)
        target : ndarray, shape (N,)
        names : sequence of str
            Parameter names, used in error messages.
        instruments : ndarray, shape (N, n), optional
            Instrumental variables Z; θ solves ZᵀΦ θ = Zᵀ target.
        bounds : Bounds, optional
            Box constraints (plain least squares only).
        """
        self.check_excitation(phi, names, data_key)
        if instruments is not None:
            if bounds is not None and (np.any(np.isfinite(bounds.lb)) or np.any(np.isfinite(bounds.ub))):
                raise ConfigError("method.bounds", "bounds are not supported with instrumental variables")
            self.check_excitation(instruments, names, data_key)
            a = instruments.T @ phi
            s = np.linalg.svd(a, compute_uv=False)
            if s[-1] < self.rcond * s[0]:
                raise DataError(data_key, "instruments are uncorrelated with the regressors (Z'Phi is singular)")
            theta = np.linalg.solve(a, instruments.T @ target)
            message = "instrumental variables"
        elif bounds is not None and (np.any(np.isfinite(bounds.lb)) or np.any(np.isfinite(bounds.ub))):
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

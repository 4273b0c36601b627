"""The contract between an offline method and a solver: a tuning *problem*.

An offline method turns data into a :class:`Problem`: the names of the parameters, a start point,
bounds, and what a solver can work on, namely a **batch cost** (a population array of shape
(P, n) → costs of shape (P,)) and, where the criterion is linear in θ, the **regression**
Φθ ≈ t (:class:`Regression`). A solver solves any problem it can and refuses the others with a
config error (``methods.optim``). Parameters with lb = ub are fixed: :meth:`Problem.restrict`
removes them before the search and :meth:`Problem.expand` puts them back.

>>> import numpy as np
>>> reg = Regression(np.eye(3), np.array([1.0, 2.0, 3.0]), names=("a", "b", "c"))
>>> p = Problem("demo", ("a", "b", "c"), np.zeros(3), regression=reg)
>>> float(p.batch_cost()(np.array([[1.0, 2.0, 3.0]]))[0])
0.0
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from methods.core.bounds import Bounds
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError, DataError

__all__ = ["PENALTY", "BatchCost", "Problem", "Regression", "check_excitation", "finite_costs"]

BatchCost = Callable[[np.ndarray], np.ndarray]

#: Cost given to a candidate whose cost is NaN or infinite, or which fails a hard constraint.
PENALTY = 1e30

#: Smallest accepted ratio of the smallest to the largest singular value of a column-scaled
#: regressor (the ``optimiser.rcond`` of least squares; the default of every other solver).
RCOND = 1e-8


def finite_costs(costs: np.ndarray) -> np.ndarray:
    """Costs with NaN and ±inf replaced by :data:`PENALTY` (a failed candidate is never NaN)."""
    c = np.asarray(costs, dtype=float).reshape(-1)
    return np.where(np.isfinite(c), c, PENALTY)


def check_excitation(phi: np.ndarray, names: Sequence[str], rcond: float = RCOND, data_key: str = "data") -> None:
    """Raise :class:`DataError` if the columns of Φ are dependent (data not persistently exciting)."""
    norms = np.linalg.norm(phi, axis=0)
    dead = [names[int(i)] for i in np.flatnonzero(norms == 0)]
    if dead:
        raise DataError(data_key, f"data is not persistently exciting: the regressor of {', '.join(dead)} is zero")
    s = np.linalg.svd(phi / norms, compute_uv=False)
    if s[-1] < rcond * s[0]:
        _, _, vt = np.linalg.svd(phi / norms, full_matrices=False)
        involved = [names[int(i)] for i in np.flatnonzero(np.abs(vt[-1]) > 0.1)]
        raise DataError(data_key, f"data is not persistently exciting for the controller class: "
                                  f"regressors of {', '.join(involved)} are linearly dependent "
                                  f"(singular value ratio {s[-1] / s[0]:.1e} < {rcond:g})")


@dataclass(frozen=True, eq=False)
class Regression:
    """A criterion linear in θ: J(θ) = ‖t − Φθ‖²/N, or the instrumental-variable equation ZᵀΦθ = Zᵀt.

    Attributes
    ----------
    phi : ndarray (N, n)
    target : ndarray (N,)
    instruments : ndarray (N, n) or None
        Instruments Z (no cost function then: an IV estimate is not a minimiser).
    names : tuple of str
        Parameter names, for error messages.
    data_key : str
        The data's source (a file or ``data``), named in excitation errors.
    """

    phi: np.ndarray
    target: np.ndarray
    instruments: np.ndarray | None = None
    names: tuple[str, ...] = ()
    data_key: str = "data"

    def batch_cost(self) -> BatchCost:
        """J(θ) = ‖t − Φθ‖²/N for a population Θ (P, n), from the normal-equation terms."""
        if self.instruments is not None:
            raise ConfigError("method.instrument", "instrumental variables need optimiser=least_squares")
        check_excitation(self.phi, self.names, RCOND, self.data_key)
        n = self.target.size
        g, h, c = self.phi.T @ self.phi, self.phi.T @ self.target, float(self.target @ self.target)

        def cost(theta: np.ndarray) -> np.ndarray:
            theta = np.atleast_2d(theta)
            return (c - 2 * theta @ h + np.einsum("pi,ij,pj->p", theta, g, theta)) / n

        return cost

    def restrict(self, free: np.ndarray, fixed_values: np.ndarray) -> Regression:
        """The regression in the free parameters, the fixed ones moved to the target."""
        t = self.target - self.phi[:, ~free] @ fixed_values
        z = None if self.instruments is None else self.instruments[:, free]
        names = tuple(n for n, f in zip(self.names, free, strict=False) if f)  # (a regression may have no names)
        return Regression(self.phi[:, free], t, z, names, self.data_key)


@dataclass(frozen=True, eq=False)
class Problem:
    """What an offline method hands to a solver.

    Attributes
    ----------
    method : str
        The method's name (named in a solver's refusal).
    names : tuple of str
        Parameter names.
    x0 : ndarray (n,)
        Start point (the initial controller, plus method extras such as a dead zone).
    bounds : Bounds or None
    cost : callable or None
        Batch cost (P, n) → (P,); None when the regression defines it.
    regression : Regression or None
        Present when the criterion is linear in θ.
    x0_key : str or mapping
        Config key of the start point, named when it lies outside the bounds; a mapping gives the
        key of each parameter that has its own (e.g. ``{"a": "method.a0"}``), the others
        ``acquire.initial_params``.
    controller : LinearController or None
        The controller parameterisation the parameters belong to (their first
        ``controller.n_params``); the default :meth:`methods.base.OfflineMethod.result` builds C(θ) from it.
    context : object
        The method's own prepared data, read back only by that method's ``result``.
    """

    method: str
    names: tuple[str, ...]
    x0: np.ndarray
    bounds: Bounds | None = None
    cost: BatchCost | None = None
    regression: Regression | None = None
    x0_key: str | Mapping[str, str] = "acquire.initial_params"
    controller: LinearController | None = None
    context: Any = None
    _fixed: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return len(self.names)

    def batch_cost(self, solver: str = "solver") -> BatchCost:
        """The batch cost, from the regression if the method gives none."""
        if self.cost is not None:
            return self.cost
        if self.regression is not None:
            return self.regression.batch_cost()
        raise ConfigError("optimiser", f"{solver} minimises a batch cost, which {self.method} does not define")

    def fixed(self) -> np.ndarray:
        """Mask of the parameters fixed by lb = ub."""
        return np.zeros(self.n, dtype=bool) if self.bounds is None else self.bounds.fixed

    def restrict(self) -> Problem:
        """The same problem in the free parameters only (lb < ub); itself if none is fixed."""
        fixed = self.fixed()
        if self.bounds is None or not fixed.any():
            return self
        free, cost_of = ~fixed, self.cost
        values = self.bounds.lb[fixed]
        full = np.array(self.x0, dtype=float)

        def expand(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            out = np.repeat(full[None, :], x.shape[0], axis=0)
            out[:, free] = x
            out[:, fixed] = values
            return out

        cost = None if cost_of is None else (lambda x: cost_of(expand(x)))
        reg = None if self.regression is None else self.regression.restrict(free, values)
        return replace(self, names=tuple(n for n, f in zip(self.names, free, strict=True) if f), x0=full[free],
                       bounds=self.bounds.subset(free), cost=cost, regression=reg, _fixed=(free, values))

    def expand(self, x: np.ndarray) -> np.ndarray:
        """A point of the restricted problem as a point of the full one (itself if nothing was fixed)."""
        if self._fixed is None:
            return np.asarray(x, dtype=float)
        free, values = self._fixed
        out = np.empty(free.size)
        out[free] = x
        out[~free] = values
        return out

"""The contract every solver honours.

A solver solves a :class:`~methods.core.problem.Problem`: :meth:`Solver.solve` removes the fixed
parameters (lb = ub), checks the start point, hands the rest to the solver's :meth:`Solver._solve`
and puts the fixed values back. Population solvers minimise the problem's **batch** cost (a
population array of shape (P, n) → costs of shape (P,)) within bounds, from x0, with a seed; least
squares solves its regression. A solver that cannot solve a problem refuses it with a config
error naming ``optimiser``. A failed candidate gets a finite penalty, never NaN
(:func:`~methods.core.problem.finite_costs`).
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.problem import Problem

log = logging.getLogger(__name__)

Progress = Callable[[int, float], None]


@dataclass(frozen=True, eq=False)
class OptimResult:
    """Outcome of one optimisation.

    Attributes
    ----------
    x : ndarray
        Best point found.
    cost : float
        Its cost.
    n_evals : int
        Number of cost evaluations (candidates).
    history : ndarray
        Best cost so far after each iteration.
    n_iter : int
        Iterations (generations) run.
    message : str
        Why it stopped.
    """

    x: np.ndarray
    cost: float
    n_evals: int
    history: np.ndarray
    n_iter: int
    message: str = ""


class ProgressLog:
    """Collects the best cost per iteration and reports it to a callback at most every ``every_s``."""

    def __init__(self, callback: Progress | None, every_s: float = 1.0, name: str = "optimiser"):
        self.callback = callback
        self.every_s = every_s
        self.name = name
        self.history: list[float] = []
        self._last = time.perf_counter()

    def __call__(self, best: float) -> None:
        self.history.append(float(best))
        now = time.perf_counter()
        if now - self._last >= self.every_s:
            self._last = now
            log.info("%s iteration %d: best cost %.6g", self.name, len(self.history), best)
        if self.callback is not None:
            self.callback(len(self.history), float(best))

    def done(self) -> np.ndarray:
        if self.history:
            log.info("%s finished after %d iterations: best cost %.6g", self.name, len(self.history), self.history[-1])
        return np.asarray(self.history)


class Solver(ABC):
    """A solver of tuning problems.

    Parameters
    ----------
    seed : int
        Seed of the solver's random numbers; the same seed gives the same result.
    """

    name = "solver"
    #: True if the solver searches from the start point (which must then lie in the bounds).
    uses_start = True

    def __init__(self, seed: int = 0):
        self.seed = checks.whole(seed, "seed", 0)

    def prepare(self) -> None:
        """Import the library :meth:`solve` runs on (``cma``, ``pyswarms``) before the tune stage's
        clock starts: the stage's time (``tune_time_s``) is the tuning's, not the import's."""
        return None  # (least squares and no search import nothing of their own)

    def solve(self, problem: Problem, progress: Progress | None = None) -> OptimResult:
        """Solve ``problem``: the fixed parameters (lb = ub) are held, the others searched."""
        free = problem.restrict()
        if self.uses_start:
            self.check_start(free)  # (a fixed parameter starts at its value)
        if free.n == 0:  # everything fixed: nothing to search
            x = free.expand(np.zeros(0))
            cost = _cost_at(problem, x)
            return OptimResult(x=x, cost=cost, n_evals=1, history=np.array([cost]), n_iter=0,
                               message="every parameter is fixed (lb = ub)")
        res = self._solve(free, progress)
        return replace(res, x=free.expand(res.x))

    @abstractmethod
    def _solve(self, problem: Problem, progress: Progress | None) -> OptimResult:
        """Solve a problem with no fixed parameters."""

    @staticmethod
    def check_start(problem: Problem) -> None:
        """Refuse a start point outside the bounds (naming the problem's ``x0_key``)."""
        x0, b = np.asarray(problem.x0, dtype=float), problem.bounds
        if b is not None and not b.contains(x0):
            i = int(np.flatnonzero((x0 < b.lb) | (x0 > b.ub))[0])
            name = problem.names[i] if i < len(problem.names) else f"component {i}"
            keys = problem.x0_key
            key = keys.get(name, "acquire.initial_params") if isinstance(keys, Mapping) else keys
            raise ConfigError(key, f"the start point lies outside the bounds: {name} = {x0[i]:g}, not within "
                                   f"[{b.lb[i]:g}, {b.ub[i]:g}] (start point {x0.tolist()})")


def _cost_at(problem: Problem, x: np.ndarray) -> float:
    """The criterion at one point (the mean squared residual of a regression)."""
    if problem.cost is not None:
        return float(problem.cost(x[None, :])[0])
    if problem.regression is not None:
        res = problem.regression.target - problem.regression.phi @ x
        return float(res @ res / res.size)
    return float("nan")


class NoSearch(Solver):
    """The solver of a run with no optimiser: it holds fixed parameters and refuses to search."""

    name = "none"
    uses_start = False

    def _solve(self, problem: Problem, progress: Progress | None) -> OptimResult:
        raise ConfigError("optimiser", f"{problem.method} has parameters to search ({', '.join(problem.names)}): "
                                       "choose an optimiser (optimiser=least_squares, cmaes or pso)")

"""Particle swarm optimisation (``pyswarms`` GlobalBestPSO) on a batch cost.

The whole swarm is one call of the batch cost per iteration. pyswarms draws from numpy's global
random state and reconfigures the root logger when an optimiser is built (it honours ``LOG_CFG``):
the seed is applied to a saved-and-restored global state, and ``LOG_CFG`` points at an incremental
logging configuration that changes nothing, so the run's log stays intact.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.problem import Problem, finite_costs
from methods.optim.base import OptimResult, Progress, ProgressLog, Solver

LOG_CFG = Path(__file__).with_name("pyswarms_logging.yaml")


class PSO(Solver):
    """Global-best PSO.

    Parameters
    ----------
    n_particles : int
        Swarm size.
    iters : int
        Iterations.
    c1, c2, w : float
        Cognitive, social and inertia coefficients.
    seed : int
        Seed; the same seed gives the same result.
    """

    name = "pso"

    def __init__(self, n_particles: int = 40, iters: int = 60, c1: float = 0.5, c2: float = 0.3, w: float = 0.9,
                 seed: int = 0):
        super().__init__(seed)
        self.n_particles = checks.whole(n_particles, "n_particles", 2, checks.LIMITS["particles"])
        self.iters = checks.whole(iters, "iters", 1, checks.LIMITS["iterations"])
        self.options = {key: checks.nonnegative(value, key) for key, value in (("c1", c1), ("c2", c2), ("w", w))}

    def prepare(self) -> None:
        os.environ.setdefault("LOG_CFG", str(LOG_CFG))
        import pyswarms.single  # noqa: F401 - imported for its time only, before the stage's clock

    def _solve(self, problem: Problem, progress: Progress | None) -> OptimResult:
        bounds = problem.bounds
        x0 = np.asarray(problem.x0, dtype=float)
        if bounds is None or not bounds.finite:
            raise ConfigError("method.bounds", "PSO needs finite lb and ub for every parameter")
        cost = problem.batch_cost(self.name)
        os.environ.setdefault("LOG_CFG", str(LOG_CFG))
        from pyswarms.single import GlobalBestPSO

        log = ProgressLog(progress, name=self.name)
        state = {"best": float(finite_costs(cost(x0[None, :]))[0]), "x": x0.copy(), "evals": 1}

        def batch(pos: np.ndarray) -> np.ndarray:
            f = finite_costs(cost(pos))
            state["evals"] += f.size
            i = int(np.argmin(f))
            if f[i] < state["best"]:
                state["best"], state["x"] = float(f[i]), pos[i].copy()
            log(state["best"])
            return f

        saved = np.random.get_state()
        try:
            np.random.seed(self.seed % (2**32))
            init = np.random.uniform(bounds.lb, bounds.ub, size=(self.n_particles, x0.size))
            init[0] = x0  # the initial controller is one of the particles
            opt = GlobalBestPSO(n_particles=self.n_particles, dimensions=x0.size, options=self.options,
                                bounds=(bounds.lb, bounds.ub), init_pos=init)
            opt.optimize(batch, iters=self.iters, verbose=False)
        finally:
            np.random.set_state(saved)
        return OptimResult(x=state["x"], cost=state["best"], n_evals=state["evals"], history=log.done(),
                           n_iter=self.iters, message=f"{self.iters} iterations")

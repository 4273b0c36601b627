"""CMA-ES (the ``cma`` package) on a batch cost, searching in normalised coordinates.

With finite bounds the search runs on normalised coordinates z, x = lb + (ub − lb)·fold(z), where
fold reflects z into [0, 1]ⁿ, so one step size ``sigma0`` suits parameters of very different scales
(the M-VRFT-D box [400, 4, 2000, 90]) and every evaluated point lies in the box. The folding is done
here, vectorised over the population, rather than by cma's per-candidate bound transformation.
Each generation's population is evaluated in one call of the batch cost.
"""

from __future__ import annotations

import sys
import warnings
from types import ModuleType

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.problem import Problem, finite_costs
from methods.optim.base import OptimResult, Progress, ProgressLog, Solver


def import_cma() -> ModuleType:
    """``cma``, without the matplotlib it would import for nothing.

    The package imports ``cma.s``, shortcuts for interactive use that import ``matplotlib.pyplot``
    (about 0.8 s) inside ``try``/``except ImportError``; its other uses of matplotlib are imports
    inside its plotting functions. The solver plots nothing, and a run that draws imports pyplot
    itself. So what of matplotlib is not imported yet is made unimportable while ``cma`` imports
    (``sys.modules[name] = None``), and importable again afterwards: only ``cma.s``'s plotting
    shortcuts are missing from ``cma`` then.
    """
    if "cma" in sys.modules:
        import cma

        return cma
    blocked = [name for name in ("matplotlib", "matplotlib.pyplot") if name not in sys.modules]
    for name in blocked:
        sys.modules[name] = None  # type: ignore[assignment]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (cma's "Could not import matplotlib.pyplot")
            import cma
    finally:
        for name in blocked:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]
    return cma


class CMAES(Solver):
    """Covariance matrix adaptation evolution strategy.

    Parameters
    ----------
    sigma0 : float
        Initial step size, as a fraction of the box width (bounded) or absolute (unbounded).
    popsize : int or None
        Population per generation (None: cma's default 4 + 3 ln n).
    max_iter : int
        Largest number of generations.
    tolfun : float
        Stop when the cost range over recent generations falls below it.
    seed : int
        Seed; the same seed gives the same result.
    """

    name = "cmaes"

    def __init__(self, sigma0: float = 0.3, popsize: int | None = None, max_iter: int = 500,
                 tolfun: float = 1e-11, tolx: float = 1e-11, seed: int = 0):
        super().__init__(seed)
        self.sigma0 = checks.positive(sigma0, "sigma0")
        self.popsize = checks.optional(checks.whole, popsize, "popsize", 2, checks.LIMITS["particles"])
        self.max_iter = checks.whole(max_iter, "max_iter", 1, checks.LIMITS["iterations"])
        self.tolfun = checks.nonnegative(tolfun, "tolfun")
        self.tolx = checks.nonnegative(tolx, "tolx")

    def prepare(self) -> None:
        import_cma()

    def _solve(self, problem: Problem, progress: Progress | None) -> OptimResult:
        cma = import_cma()

        cost, bounds = problem.batch_cost(self.name), problem.bounds
        x0 = np.asarray(problem.x0, dtype=float)
        if bounds is not None and not bounds.finite:
            raise ConfigError("method.bounds", "CMA-ES needs finite lb and ub for every parameter")
        scaled = bounds is not None
        if scaled:
            width = bounds.ub - bounds.lb
            width = np.where(width > 0, width, 1.0)

            def to_x(z):
                # z ∈ ℝⁿ folded into [0, 1]ⁿ by reflection at the faces (vectorised over the
                # population), then scaled to the box: every evaluated point lies inside the bounds.
                r = np.mod(np.asarray(z), 2.0)
                return bounds.lb + width * np.where(r > 1.0, 2.0 - r, r)

            z0 = (x0 - bounds.lb) / width
        else:
            to_x = lambda z: np.asarray(z)
            z0 = x0
        # cma treats seed 0 as "use the clock": map every seed to a fixed positive integer.
        seed = int(np.random.SeedSequence(self.seed).generate_state(1)[0] % (2**31 - 2)) + 1
        opts = {"seed": seed, "maxiter": self.max_iter, "tolfun": self.tolfun, "tolx": self.tolx,
                "verbose": -9, "verb_disp": 0, "verb_log": 0, "verb_filenameprefix": "",
                "verb_time": False}
        if self.popsize:
            opts["popsize"] = self.popsize
        es = cma.CMAEvolutionStrategy(z0.tolist(), self.sigma0, opts)
        log = ProgressLog(progress, name=self.name)
        best_x, best_f, n_evals = x0.copy(), float(finite_costs(cost(x0[None, :]))[0]), 1
        while not es.stop():
            zs = es.ask()
            xs = to_x(np.array(zs))
            f = finite_costs(cost(xs))
            n_evals += f.size
            es.tell(zs, f.tolist())
            i = int(np.argmin(f))
            if f[i] < best_f:
                best_f, best_x = float(f[i]), xs[i].copy()
            log(best_f)
        history = log.done()
        stop = ", ".join(f"{k}={v}" for k, v in es.stop().items())
        return OptimResult(x=best_x, cost=best_f, n_evals=n_evals, history=history, n_iter=int(es.countiter),
                           message=stop)

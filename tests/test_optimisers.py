"""Optimiser interface: batch costs, bounds, seeds, penalties, progress."""

from __future__ import annotations

import os

import numpy as np
import pytest

from methods.core.bounds import Bounds
from methods.core.errors import ConfigError
from methods.core.problem import PENALTY, Problem, finite_costs
from methods.optim.cmaes import CMAES


def problem(cost, x0, bounds, key="x0"):
    """A problem of a batch cost on parameters x0, x1, ..."""
    return Problem("test", tuple(f"x{i}" for i in range(len(x0))), np.asarray(x0, dtype=float), bounds=bounds,
                   cost=cost, x0_key=key)


def shifted_rosenbrock(x):
    x = np.atleast_2d(x)
    a, b = x[:, 0] - 1.0, x[:, 1] - 2.0
    return (1 - a) ** 2 + 100 * (b - a ** 2) ** 2


def test_cmaes_reaches_known_optimum_in_box_and_is_deterministic(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    calls = []

    def cost(pop):
        calls.append(pop.shape)
        return shifted_rosenbrock(pop)

    bounds = Bounds(np.array([-3.0, -3.0]), np.array([5.0, 6.0]))
    steps = []
    res = CMAES(seed=1, max_iter=400).solve(problem(cost, [0.0, 0.0], bounds), progress=lambda i, f: steps.append(f))
    np.testing.assert_allclose(res.x, [2.0, 3.0], atol=1e-4)
    assert res.cost < 1e-8
    assert all(len(s) == 2 and s[1] == 2 for s in calls)  # whole populations, one call each
    assert res.n_evals == sum(s[0] for s in calls)
    assert len(steps) == res.n_iter == res.history.size and np.all(np.diff(res.history) <= 0)
    again = CMAES(seed=1, max_iter=400).solve(problem(shifted_rosenbrock, [0.0, 0.0], bounds))
    np.testing.assert_array_equal(again.x, res.x)
    assert not os.listdir(tmp_path)  # no outcmaes/ clutter


def test_cmaes_penalises_non_finite_candidates():
    def cost(pop):
        c = np.sum((pop - 0.5) ** 2, axis=1)
        c[pop[:, 0] > 0.8] = np.nan
        return c

    res = CMAES(seed=0, max_iter=100).solve(problem(cost, [0.1, 0.1], Bounds(np.zeros(2), np.ones(2))))
    assert np.isfinite(res.cost) and res.cost < 1e-8
    np.testing.assert_array_equal(finite_costs(np.array([1.0, np.nan, np.inf])), [1.0, PENALTY, PENALTY])


def test_bounds_errors():
    with pytest.raises(ConfigError, match="bounds: lb > ub for KI: 2.0 > 1.0"):
        Bounds.from_config({"lb": [0, 2], "ub": [1, 1]}, ["KP", "KI"])
    with pytest.raises(ConfigError, match=r"bounds.ub: expected 2 values"):
        Bounds.from_config({"ub": [1]}, ["KP", "KI"])
    with pytest.raises(ConfigError, match=r"x0: the start point lies outside the bounds: x0 = 5, not within \[0, 1\]"):
        CMAES().solve(problem(shifted_rosenbrock, [5.0], Bounds(np.zeros(1), np.ones(1)), key="x0"))


def test_every_solver_holds_fixed_parameters():
    """lb = ub fixes a parameter: least squares, CMA-ES and PSO search the others and return it as fixed."""
    from methods.core.problem import Regression
    from methods.optim.least_squares import LeastSquares
    from methods.optim.pso import PSO

    rng = np.random.default_rng(0)
    phi = rng.normal(size=(200, 3))
    truth = np.array([1.5, -0.5, 2.0])
    target = phi @ truth
    bounds = Bounds(np.array([-5.0, 0.7, -5.0]), np.array([5.0, 0.7, 5.0]))  # the middle one fixed at 0.7
    reg = Regression(phi, target, names=("a", "b", "c"))
    p = Problem("test", ("a", "b", "c"), np.zeros(3) + [0, 0.7, 0], bounds=bounds, regression=reg)
    # the best a, c with b = 0.7, from least squares on the remaining columns
    expect = np.linalg.lstsq(phi[:, [0, 2]], target - 0.7 * phi[:, 1], rcond=None)[0]
    for solver in (LeastSquares(), CMAES(seed=0), PSO(n_particles=30, iters=150, seed=0)):
        res = solver.solve(p)
        assert res.x[1] == 0.7, solver.name
        np.testing.assert_allclose(res.x[[0, 2]], expect, atol=1e-6 if solver.name != "pso" else 1e-2,
                                   err_msg=solver.name)
    # a fixed parameter starts at its value wherever x0 puts it; the others must start in the box
    every = Problem("test", ("a",), np.array([3.0]), bounds=Bounds(np.array([2.0]), np.array([2.0])),
                    cost=lambda x: np.sum((x - 1.0) ** 2, axis=1), x0_key="k")
    res = CMAES().solve(every)
    assert res.x.tolist() == [2.0] and res.cost == 1.0 and "fixed" in res.message
    with pytest.raises(ConfigError, match=r"k: the start point lies outside the bounds: c = 9, not within \[-5, 5\]"):
        CMAES().solve(Problem("test", ("a", "b", "c"), np.array([0.0, 0.7, 9.0]), bounds=bounds, regression=reg,
                              x0_key="k"))


def test_solvers_refuse_what_they_cannot_solve():
    """Least squares needs a regression; a population solver needs a batch cost; IV only by least squares."""
    from methods.core.problem import Regression
    from methods.optim.least_squares import LeastSquares

    cost_only = Problem("mvrft_d", ("a",), np.zeros(1), bounds=Bounds(np.zeros(1), np.ones(1)), cost=shifted_rosenbrock)
    with pytest.raises(ConfigError, match="optimiser: least_squares solves criteria linear in the parameters; mvrft_d's"):
        LeastSquares().solve(cost_only)
    rng = np.random.default_rng(1)
    phi = rng.normal(size=(50, 2))
    iv = Problem("vrft", ("a", "b"), np.zeros(2), bounds=Bounds(-np.ones(2), np.ones(2)),
                 regression=Regression(phi, phi @ [0.5, 0.2], instruments=phi, names=("a", "b")))
    with pytest.raises(ConfigError, match="method.instrument: instrumental variables need optimiser=least_squares"):
        CMAES().solve(iv)
    np.testing.assert_allclose(LeastSquares().solve(Problem("vrft", ("a", "b"), np.zeros(2), regression=iv.regression)).x,
                               [0.5, 0.2])


@pytest.mark.parametrize("solver", ["cmaes", "pso"])
def test_the_tune_time_starts_after_the_solvers_library_is_imported(solver, monkeypatch):
    """``tune_time_s`` is the tuning's: the solver's library (cma imports matplotlib's pyplot) is
    imported by :meth:`Solver.prepare` before the stage's clock starts, and ``prepare`` imports it."""
    import sys

    import methods.base
    from methods.core.controllers import pid
    from methods.core.experiment import Experiment
    from methods.mvrft import ModifiedVRFT
    from methods.optim.pso import PSO

    make = {"cmaes": lambda: CMAES(seed=0, max_iter=3), "pso": lambda: PSO(n_particles=4, iters=2, seed=0)}[solver]
    library = {"cmaes": "cma", "pso": "pyswarms.single"}[solver]
    monkeypatch.delitem(sys.modules, library, raising=False)  # (imported again, as a new process does)
    make().prepare()
    assert library in sys.modules

    events, clock = [], methods.base.time.perf_counter
    monkeypatch.setattr(methods.base.time, "perf_counter", lambda: events.append("clock") or clock())
    s = make()
    prepare = s.prepare
    monkeypatch.setattr(s, "prepare", lambda: events.append("prepare") or prepare())
    ts, n = 1e-3, 400
    rng = np.random.default_rng(0)
    u = rng.standard_normal(n)
    c = pid(ts, form="velocity", bounds={"lb": [0, 0, 0], "ub": [400, 4, 2000]})
    exp = Experiment(ts=ts, t=np.arange(n) * ts, r=u, u=u, y=np.cumsum(u) * ts)
    res = ModifiedVRFT({"num": [1.0], "den": [0.01, 1.0]}).tune(exp, c, s, np.array([4.0, 0.1, 1.0]))
    assert events[:2] == ["prepare", "clock"] and events.count("prepare") == 1, events
    assert res.tune_time_s > 0

"""FRIT offline (section II of the FRIT-RLS paper): FRIT, FRIT-LS (eq 1) and FRIT-D."""

from __future__ import annotations

import numpy as np
import pytest

from methods.core.analysis import characteristic_polynomial
from methods.core.controllers import pid
from methods.core.experiment import Experiment
from methods.core.transfer import DiscreteTF
from methods.frit import FRIT, FRITD, FRITLS
from methods.optim.cmaes import CMAES
from methods.optim.least_squares import LeastSquares
from pipeline.stages.loop import closed_loop
from plants.linear import LinearPlant

TS = 1e-3


def ideal_linear_case(theta_star=(30.0, 0.05, 100.0)):
    """A linear plant, a velocity PID C*, M = G C*/(1 + G C*): C* is FRIT's exact solution."""
    plant = LinearPlant([2.975], [0.004, 1.0, 0.0], sample_time=TS)
    g = plant.model
    c = pid(TS, form="velocity", bounds={"lb": [0, 0, 0], "ub": [400, 4, 2000]})
    cs = c.tf(theta_star)
    m = DiscreteTF(np.convolve(g.b, cs.b), characteristic_polynomial(g, cs), TS)
    t = np.arange(2000) * TS
    r = 15 * np.sin(2 * np.pi * t / 2)
    d0 = closed_loop(plant, c.tf([4.0, 0.1, 1.0]), r)
    return c, m, Experiment(ts=TS, t=t, r=r, u=d0.u, y=d0.y)


def test_frit_ls_recovers_the_ideal_pid_exactly():
    c, m, exp = ideal_linear_case()
    res = FRITLS(m).tune(exp, c, LeastSquares(), np.array([4.0, 0.1, 1.0]))
    np.testing.assert_allclose(res.theta, [30.0, 0.05, 100.0], rtol=1e-6)
    assert res.cost < 1e-12


def test_frit_recovers_the_ideal_pid():
    c, m, exp = ideal_linear_case()
    method = FRIT(m)
    cost = method.problem(exp, c, np.array([4.0, 0.1, 1.0])).cost
    assert cost(np.array([[30.0, 0.05, 100.0]]))[0] < 1e-14
    res = method.tune(exp, c, CMAES(seed=0), np.array([4.0, 0.1, 1.0]))
    np.testing.assert_allclose(res.theta, [30.0, 0.05, 100.0], rtol=1e-3)


def test_frit_d_recovers_pid_and_dead_zone_on_the_ideal_usm():
    from helpers import ideal_usm_case

    plant, g, c, m, exp = ideal_usm_case()
    res = FRITD(m, a_bounds=[0, 90]).tune(exp, c, CMAES(seed=0), np.array([4.0, 0.1, 1.0]))
    np.testing.assert_allclose(res.theta, [40.0, 0.05, 150.0, 30.0], rtol=2e-3)
    assert res.compensator.a == pytest.approx(30.0, abs=0.05)


def test_frit_d_in_the_table1_report(run):
    doc, _ = run("plant=usm_load", "method=frit_d", "experiment=table1", "case=case1")
    assert doc["status"] == "ok", doc["error"]
    assert abs(doc["metrics"]["a_hat"] - 30.0) <= 3.0
    assert doc["metrics"]["J"] < doc["metrics"]["J0"] / 20


def test_frit_ls_by_a_population_solver_equals_least_squares():
    """FRIT-LS poses a regression: CMA-ES minimises it within bounds to the least-squares solution."""
    c, m, exp = ideal_linear_case()
    box = FRITLS(m, bounds={"lb": [0, 0, 0], "ub": [400, 4, 2000]})
    exact = box.tune(exp, c, LeastSquares())
    cma = box.tune(exp, c, CMAES(seed=0, max_iter=400), np.array([4.0, 0.1, 1.0]))
    np.testing.assert_allclose(cma.theta, exact.theta, rtol=1e-4)

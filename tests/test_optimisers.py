"""Optimiser interface: batch costs, bounds, seeds, penalties, progress."""

from __future__ import annotations

import os

import numpy as np
import pytest

from methods.errors import ConfigError
from methods.optim.base import PENALTY, Bounds, finite_costs
from methods.optim.cmaes import CMAES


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
    res = CMAES(seed=1, max_iter=400).minimize(cost, np.array([0.0, 0.0]), bounds, progress=lambda i, f: steps.append(f))
    np.testing.assert_allclose(res.x, [2.0, 3.0], atol=1e-4)
    assert res.cost < 1e-8
    assert all(len(s) == 2 and s[1] == 2 for s in calls)  # whole populations, one call each
    assert res.n_evals == sum(s[0] for s in calls)
    assert len(steps) == res.n_iter == res.history.size and np.all(np.diff(res.history) <= 0)
    again = CMAES(seed=1, max_iter=400).minimize(shifted_rosenbrock, np.array([0.0, 0.0]), bounds)
    np.testing.assert_array_equal(again.x, res.x)
    assert not os.listdir(tmp_path)  # no outcmaes/ clutter


def test_cmaes_penalises_non_finite_candidates():
    def cost(pop):
        c = np.sum((pop - 0.5) ** 2, axis=1)
        c[pop[:, 0] > 0.8] = np.nan
        return c

    res = CMAES(seed=0, max_iter=100).minimize(cost, np.array([0.1, 0.1]), Bounds(np.zeros(2), np.ones(2)))
    assert np.isfinite(res.cost) and res.cost < 1e-8
    np.testing.assert_array_equal(finite_costs(np.array([1.0, np.nan, np.inf])), [1.0, PENALTY, PENALTY])


def test_bounds_errors():
    with pytest.raises(ConfigError, match="bounds: lb > ub for KI: 2.0 > 1.0"):
        Bounds.from_config({"lb": [0, 2], "ub": [1, 1]}, ["KP", "KI"])
    with pytest.raises(ConfigError, match=r"bounds.ub: expected 2 values"):
        Bounds.from_config({"ub": [1]}, ["KP", "KI"])
    with pytest.raises(ConfigError, match=r"x0: initial point \[5.0\] lies outside the bounds"):
        CMAES().minimize(shifted_rosenbrock, np.array([5.0]), Bounds(np.zeros(1), np.ones(1)))

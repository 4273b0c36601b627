"""Every consumer of randomness in a run has its own stream (methods.core.seeds)."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from helpers import compose


def _streams_of_a_run(seed: int) -> dict[str, np.ndarray]:
    """What each consumer of one run draws: the data signal, the noise of every run, the optimiser's."""
    from pipeline import config

    comps = config.load(["plant=g2", "data=white_noise", "plant.noise_std=0.1", "acquire.loop=open", "acquire.repeats=3",
                         "validate.repeats=2", "method.instrument=repeat", "optimiser=cmaes", f"seed={seed}"]).components
    ts = comps.plant.sample_time
    x = comps.source.generate(ts)[1]
    n, s = x.size, comps.streams
    out = {"data": x}
    out.update({f"acquire {i}": comps.plant.noise(n, s.acquisition(i)) for i in range(3)})
    out["instrument"] = comps.plant.noise(n, s.instrument())
    out.update({f"validate {i}": comps.plant.noise(n, s.validation(i)) for i in range(2)})
    out["optimiser"] = np.random.default_rng(comps.solver.seed).standard_normal(n)
    return out


def test_every_stream_of_a_run_is_its_own():
    """Pairwise sample correlations are at noise level; the same seed reproduces every stream, another
    seed changes every one."""
    a = _streams_of_a_run(0)
    n = a["data"].size
    for (ka, xa), (kb, xb) in itertools.combinations(a.items(), 2):
        assert abs(np.corrcoef(xa, xb)[0, 1]) < 5 / np.sqrt(n), (ka, kb)
    again, other = _streams_of_a_run(0), _streams_of_a_run(1)
    for k in a:
        np.testing.assert_array_equal(again[k], a[k], err_msg=k)
        assert not np.array_equal(other[k], a[k]), k


def test_measurement_noise_is_not_a_copy_of_the_input(run):
    """An open-loop white-noise experiment with output noise: the noise (y minus the noise-free response
    to u) is uncorrelated with u. (With seed-number streams it was u scaled: correlation 1.)"""
    from plants.linear import LinearPlant

    doc, out = run("plant=g2", "data=white_noise", "plant.noise_std=0.1", "acquire.loop=open", "data.duration=20")
    assert doc["status"] == "ok", doc["error"]
    df = pd.read_csv(out / "experiment.csv")
    cfg = compose(["plant=g2"])
    clean = LinearPlant(list(cfg.plant.num), list(cfg.plant.den), sample_time=0.01).simulate_open_loop(df.u.to_numpy())[1]
    noise = df.y.to_numpy() - clean
    assert noise.std() == pytest.approx(0.1, rel=0.05)
    assert abs(np.corrcoef(noise, df.u)[0, 1]) < 5 / np.sqrt(len(df))


def test_a_consumer_seed_is_named_in_its_error(run):
    doc, _ = run("plant=g1", "plant.seed=-1", "data.duration=5", expect_fail=True)
    assert doc["error"].startswith("plant.seed: must be a whole number >= 0")

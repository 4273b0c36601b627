"""The block simulation of a discrete state-space system (methods.core.statespace) against scipy's
sample-by-sample ``dlsim``, and the linear loops built on it against their transfer functions."""

import numpy as np
import pytest
from scipy import signal

from methods.core.statespace import BLOCK, simulate


def _system(rng, n, p, q, radius):
    a = rng.normal(size=(n, n))
    a *= radius / np.max(np.abs(np.linalg.eigvals(a)))  # (spectral radius as asked)
    return a, rng.normal(size=(n, q)), rng.normal(size=(p, n)), rng.normal(size=(p, q))


@pytest.mark.parametrize("n,p,q,samples", [(4, 2, 1, 5000), (6, 4, 2, 3 * BLOCK), (3, 1, 1, BLOCK + 1),
                                           (2, 1, 1, 7), (1, 1, 1, 1), (8, 2, 2, 2 * BLOCK - 1)])
def test_the_blocks_give_dlsim_s_outputs_to_rounding(n, p, q, samples):
    rng = np.random.default_rng(n * 100 + samples)
    a, b, c, d = _system(rng, n, p, q, 0.97)  # (lightly damped: rounding would add up over the record)
    u, x0 = rng.normal(size=(samples, q)), rng.normal(size=n)
    _, expected, _ = signal.dlsim((a, b, c, d, 1.0), u, x0=x0)
    got = simulate(a, b, c, d, u, x0)
    assert got.shape == (samples, p)
    np.testing.assert_allclose(got, expected.reshape(samples, p), rtol=0, atol=1e-12 * np.abs(expected).max())


def test_a_plant_behind_a_long_delay_line_as_dlsim():
    """A lightly damped second-order plant behind 150 samples of delay (the state of a delayed
    plant: Aᴸ by squaring above 64 states)."""
    n = 152
    a = np.zeros((n, n))
    a[0, 0], a[0, 1], a[1, 0] = 1.96, -0.9801, 1.0  # poles 0.99 ± 0j
    a[2, 150], a[3:, 2:-1] = 0.0, np.eye(n - 3)  # (the delay line's shift)
    a[0, -1] = 0.01  # the plant takes the oldest sample
    b, c, d = np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, 1))
    b[2, 0], c[0, 0] = 1.0, 1.0
    u = np.random.default_rng(2).normal(size=(2000, 1))
    _, expected, _ = signal.dlsim((a, b, c, d, 1.0), u)
    got = simulate(a, b, c, d, u)
    assert np.abs(expected[:151]).max() == 0.0 and np.abs(got[:151]).max() == 0.0  # (nothing before the delay)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_an_unstable_system_diverges_as_it_does_sample_by_sample():
    rng = np.random.default_rng(1)
    a, b, c, d = _system(rng, 3, 1, 1, 1.8)
    u = rng.normal(size=(1500, 1))
    with np.errstate(over="ignore", invalid="ignore"):
        _, expected, _ = signal.dlsim((a, b, c, d, 1.0), u)
    got = simulate(a, b, c, d, u)
    finite = np.isfinite(expected[:, 0])
    assert 0 < finite.sum() < 1500 and abs(int(np.isfinite(got[:, 0]).sum()) - int(finite.sum())) <= 2
    early = slice(0, 200)  # (before the growth leaves the range where rounding is relative)
    np.testing.assert_allclose(got[early], expected[early], rtol=1e-9)


def test_a_system_without_state_is_its_feedthrough():
    u = np.arange(6.0)[:, None]
    np.testing.assert_array_equal(simulate(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[2.0]], u), 2 * u)


def test_the_linear_closed_loop_is_the_closed_loop_transfer_function():
    """G1's loop under a PI, simulated by blocks, against lfilter of T = GC/(1 + GC) and of C/(1 + GC)."""
    from methods.core.analysis import characteristic_polynomial
    from methods.core.controllers import pid
    from pipeline.stages.loop import closed_loop
    from plants.linear import LinearPlant

    plant = LinearPlant([1.0], [10.0, 1.0], sample_time=0.1)
    c = pid(0.1).tf(np.array([2.0, 0.5, 0.0]))
    g = plant.model
    r = np.where(np.arange(3000) < 10, 0.0, 1.0)
    d = closed_loop(plant, c, r, seed=0)
    den = characteristic_polynomial(g, c)
    y = signal.lfilter(np.convolve(g.b, c.b), den, r)
    u = signal.lfilter(np.convolve(c.b, g.a), den, r)
    np.testing.assert_allclose(d.y, y, atol=1e-10)
    np.testing.assert_allclose(d.u, u, atol=1e-10)
    assert abs(d.y[-1] - 1.0) < 1e-12  # (the integrator's y → r, exact)

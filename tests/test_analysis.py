"""Loop analysis of long delays: the closed-loop pole radius without the roots of the full degree."""

from __future__ import annotations

import numpy as np
import pytest

from methods.core.analysis import ROOTS_DEGREE, _roots_outside, closed_loop_radius, spectral_radius
from methods.core.transfer import DiscreteTF


def loop(delay: int, kp: float, zero: float) -> tuple[DiscreteTF, DiscreteTF]:
    """A second-order lag behind ``delay`` samples and a PI controller kp (1 − zero z⁻¹)/(1 − z⁻¹)."""
    g = DiscreteTF(np.r_[np.zeros(delay), 0.01, 0.008], np.convolve([1, -0.95], [1, -0.8]), 0.01)
    return g, DiscreteTF(np.array([kp, -kp * zero]), np.array([1.0, -1.0]), 0.01)


@pytest.mark.parametrize("delay, kp, zero", [(ROOTS_DEGREE + 5, 0.05, 0.9), (300, 0.5, 0.97), (600, 0.01, 0.97),
                                             (600, 1.0, 0.9)])
def test_the_radius_of_a_long_delay_loop_equals_the_largest_root(delay, kp, zero):
    """Stable and unstable loops alike: the ring's fixed point, Newton's method and the count give
    the largest root's magnitude np.roots gives, to rounding."""
    g, c = loop(delay, kp, zero)
    p = np.pad(np.convolve(g.a, c.a), (0, delay + 3))[: delay + 3] + np.convolve(g.b, c.b)[: delay + 3]
    expected = float(np.max(np.abs(np.roots(np.trim_zeros(p, "b")))))
    assert closed_loop_radius(g, c) == pytest.approx(expected, rel=1e-10)


def test_the_root_count_is_the_argument_principle():
    """z³⁰⁰ = 0.9³⁰⁰ has its 300 roots on |z| = 0.9: all outside 0.89, none outside 0.91."""
    p = np.r_[1.0, np.zeros(299), -0.9 ** 300]
    assert _roots_outside(p, np.log(0.89)) == 300
    assert _roots_outside(p, np.log(0.91)) == 0
    assert spectral_radius(p) == pytest.approx(0.9, rel=1e-6)


def test_the_schur_test_agrees_with_the_roots():
    """schur_stable(a) ⇔ every root of a(z⁻¹) inside the unit circle, on 3000 random polynomials of
    degree 1–6 (near the circle too) and the edge cases: a root on the circle, NaN, a zero a₀."""
    from methods.core.analysis import schur_stable

    rng = np.random.default_rng(3)
    for _ in range(3000):
        a = np.concatenate([[1.0], rng.normal(0, rng.choice([0.3, 1.0, 2.0]), rng.integers(1, 7))])
        radius = np.max(np.abs(np.roots(a)))
        if abs(radius - 1) > 1e-9:
            assert schur_stable(a) == (radius < 1), a
    assert not schur_stable(np.array([1.0, -1.0])) and schur_stable(np.array([1.0, -0.999]))
    assert not schur_stable(np.array([1.0, np.nan])) and not schur_stable(np.array([0.0, 1.0]))
    assert schur_stable(np.array([1.0])) and schur_stable(np.array([2.0, 0.5, 0.0]))


def test_sampling_and_realisations_equal_python_control():
    """discretise, realise and sample_state_space (SciPy) give python-control's coefficients and
    matrices exactly, for every preset plant and discretisation python-control samples with SciPy."""
    import control
    import yaml

    from helpers import CONF
    from methods.core.transfer import discretise, realise, sample_state_space

    for path in sorted(CONF.glob("plant/g*.yaml")):
        spec = yaml.safe_load(path.read_text())
        num, den = np.asarray(spec["num"], float), np.asarray(spec["den"], float)
        for method in ("zoh", "foh", "tustin", "euler", "backward_diff"):
            ours = discretise(num, den, 0.05, method)
            theirs = DiscreteTF.from_control(control.sample_system(control.tf(num, den), 0.05, method=method))
            np.testing.assert_array_equal(ours.b, theirs.b)
            np.testing.assert_array_equal(ours.a, theirs.a)
            sysd = control.sample_system(control.ss(control.tf(num, den)), 0.05, method=method)
            for mine, ref in zip(sample_state_space(realise(num, den), 0.05, method), (sysd.A, sysd.B, sysd.C, sysd.D)):
                np.testing.assert_array_equal(mine, ref)
    matched = discretise(np.array([1.0, 2.0]), np.array([1.0, 3.0, 2.0]), 0.1, "matched")
    ref = control.sample_system(control.tf([1.0, 2.0], [1.0, 3.0, 2.0]), 0.1, method="matched")
    np.testing.assert_allclose(matched.a, DiscreteTF.from_control(ref).a)
    a, b, c, d = realise(np.array([2.5]), np.array([1.0]))
    assert a.shape == (0, 0) and b.shape == (0, 1) and c.shape == (1, 0) and d[0, 0] == 2.5


def test_the_root_count_is_not_fooled_by_a_cluster_of_roots_at_the_circle():
    """The loop of an output-error model of G1 and a tuned PID (its largest pole at 0.994): on 256
    points every phase step is below π/2 yet the polygon winds twice; the count holds only where a
    grid of twice as many agrees, and there are no roots outside."""
    p = np.array([1.0, -4.921418692468354, 9.68800278749017, -9.53546553764891, 4.6925976343564795,
                  -0.9237161917293858, 0.0, 0.0, 0.0, 0.0, 0.00062087936757761, -0.0028341559402782343,
                  0.005191111500812806, -0.004770681443179774, 0.0022003557922967917, -0.0004075086406489203])
    from methods.core.analysis import _winding

    assert _winding(np.fft.fft(p / np.abs(p).max(), 256)) == 2  # (the coarse grid alone)
    assert np.max(np.abs(np.roots(p))) == pytest.approx(0.99419, abs=1e-5)
    assert _roots_outside(p, 0.0) == 0

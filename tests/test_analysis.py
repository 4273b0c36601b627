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

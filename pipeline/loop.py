"""Closed- and open-loop simulation of a plant with a linear controller.

Inside one sample: measure y(k), compute u(k) = C(r − y)(k) (then an optional compensator), apply
u(k). A linear plant with no actuator or sensor nonlinearity is solved exactly by filtering with the
closed-loop polynomials (vectorised over samples); every other plant is stepped sample by sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import signal

from methods.transfer import DiscreteTF, FilterState
from plants.base import Plant


@dataclass(frozen=True, eq=False)
class LoopData:
    """Signals of one simulated experiment: reference, applied input, measured output."""

    r: np.ndarray
    u: np.ndarray
    y: np.ndarray


def _pad_add(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    n = max(p.size, q.size)
    return np.pad(p, (0, n - p.size)) + np.pad(q, (0, n - q.size))


def characteristic_polynomial(g: DiscreteTF, c: DiscreteTF) -> np.ndarray:
    """A_G A_C + B_G B_C in ascending powers of z⁻¹ (roots in z are the closed-loop poles)."""
    return _pad_add(np.convolve(g.a, c.a), np.convolve(g.b, c.b))


def closed_loop_poles(g: DiscreteTF, c: DiscreteTF) -> np.ndarray:
    p = np.trim_zeros(characteristic_polynomial(g, c), "b")
    return np.roots(p) if p.size > 1 else np.array([])


def closed_loop(plant: Plant, controller: DiscreteTF, r: np.ndarray, seed: int | None = None,
                compensator: Callable[[float], float] | None = None) -> LoopData:
    """Simulate the loop of ``plant`` and ``controller`` driven by reference ``r``."""
    r = np.asarray(r, dtype=float)
    fast = compensator is None and getattr(plant, "is_linear", False)
    if fast:
        g = plant.linear_model()
        noise = plant.noise(r.size, seed)
        char = characteristic_polynomial(g, controller)
        v = r - noise
        with np.errstate(over="ignore", invalid="ignore"):
            y_true = signal.lfilter(np.convolve(g.b, controller.b), char, v)
            u = signal.lfilter(np.convolve(controller.b, g.a), char, v)
        plant.reset(seed)
        return LoopData(r=r, u=u, y=y_true + noise)
    plant.reset(seed)
    ctrl = FilterState(controller)
    n = r.size
    u = np.empty(n)
    y = np.empty(n)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n):
            y[k] = plant.output()
            v = ctrl.step(float(r[k]) - y[k])
            if compensator is not None:
                v = compensator(v)
            u[k] = plant.apply(v)
            if not np.isfinite(y[k]) or abs(y[k]) > 1e150:
                u[k + 1:] = np.nan
                y[k + 1:] = np.nan
                break
    return LoopData(r=r, u=u, y=y)


def open_loop(plant: Plant, u: np.ndarray, seed: int | None = None) -> LoopData:
    """Apply ``u`` to ``plant`` in open loop (the reference column holds ``u`` too)."""
    ua, y = plant.simulate_open_loop(np.asarray(u, dtype=float), seed)
    return LoopData(r=np.asarray(u, dtype=float), u=ua, y=y)

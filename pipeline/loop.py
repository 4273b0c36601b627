"""Closed- and open-loop simulation of a plant with a linear controller.

Inside one sample: measure y(k), compute u(k) = C(r − y)(k) (then an optional compensator), apply
u(k). A linear plant with no actuator or sensor nonlinearity is solved exactly by filtering with the
closed-loop polynomials (vectorised over samples); every other plant is stepped sample by sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from methods.transfer import DiscreteTF, FilterState
from plants.base import Plant


@dataclass(frozen=True, eq=False)
class LoopData:
    """Signals of one simulated experiment: reference, applied input, measured output.

    ``y_true`` is the output without measurement noise and sensor quantisation, where the plant
    knows it (:meth:`plants.base.Plant.true_output`); validation judges the loop on it.
    """

    r: np.ndarray
    u: np.ndarray
    y: np.ndarray
    y_true: np.ndarray | None = None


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
        noise = plant.noise(r.size, seed)
        y, u = _linear_loop(plant, controller, r, noise)
        plant.reset(seed)
        return LoopData(r=r, u=u, y=y, y_true=y - noise)
    plant.reset(seed)
    ctrl = FilterState(controller)
    n = r.size
    u = np.empty(n)
    y = np.empty(n)
    known = plant.true_output() is not None
    y_true = np.empty(n) if known else None
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n):
            if known:
                y_true[k] = plant.true_output()
            y[k] = plant.output()
            v = ctrl.step(float(r[k]) - y[k])
            if compensator is not None:
                v = compensator(v)
            u[k] = plant.apply(v)
            if not np.isfinite(y[k]) or abs(y[k]) > 1e150:
                u[k + 1:] = np.nan
                y[k + 1:] = np.nan
                if known:
                    y_true[k + 1:] = np.nan
                break
    return LoopData(r=r, u=u, y=y, y_true=y_true)


def _linear_loop(plant, controller: DiscreteTF, r: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact closed loop of a state-space plant and a controller, as one state-space system.

    With X = [x; x_c] and v = r − n: x_c⁺ = A_c x_c + B_c(v − C x), u = C_c x_c + D_c(v − C x),
    x⁺ = A x + B u; outputs y = C x + n and u. Simulated in state space (not through closed-loop
    polynomials, whose coefficients lose the integrator's exact y → r on clustered poles).
    """
    import control
    from scipy import signal as sig

    a, b, c = plant.ss
    cs = control.ss(controller.to_control())
    ac, bc, cc, dc = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (cs.A, cs.B, cs.C, cs.D))
    n, m = a.shape[0], ac.shape[0]
    dc = float(dc[0, 0])
    big_a = np.zeros((n + m, n + m))
    big_a[:n, :n] = a - dc * np.outer(b, c)
    big_b = np.zeros(n + m)
    big_b[:n] = b * dc
    if m:
        big_a[:n, n:] = np.outer(b, cc[0])
        big_a[n:, :n] = -np.outer(bc[:, 0], c)
        big_a[n:, n:] = ac
        big_b[n:] = bc[:, 0]
    out_c = np.zeros((2, n + m))
    out_c[0, :n] = c
    out_c[1, :n] = -dc * c
    if m:
        out_c[1, n:] = cc[0]
    out_d = np.array([[0.0], [dc]])
    v = r - noise
    with np.errstate(over="ignore", invalid="ignore"):
        _, out, _ = sig.dlsim((big_a, big_b[:, None], out_c, out_d, 1.0), v[:, None])
    return out[:, 0] + noise, out[:, 1]


def open_loop(plant: Plant, u: np.ndarray, seed: int | None = None) -> LoopData:
    """Apply ``u`` to ``plant`` in open loop (the reference column holds ``u`` too)."""
    ua, y = plant.simulate_open_loop(np.asarray(u, dtype=float), seed)
    return LoopData(r=np.asarray(u, dtype=float), u=ua, y=y)

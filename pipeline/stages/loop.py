"""The simulation loop: every closed- and open-loop run of a plant (acquire, validate, online tuning).

Inside one sample: measure y(k), compute u(k), apply u(k). The controller is a linear
:class:`~methods.base.LoopController` (u = C_r r − C_y y, C_r = C_y for a 1-DOF loop on e = r − y,
then an optional compensator) or an online method's per-sample :class:`~methods.base.Tuner`. A 1-DOF
loop of a linear plant with no actuator or sensor nonlinearity is one closed-loop state-space
system, simulated exactly and vectorised over samples; every other loop is stepped sample by sample,
compiled for the USM and the DC motor where numba is installed (:mod:`pipeline.stages.compiled`,
the same numbers), in Python otherwise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from methods.base import Tuner
from methods.core.results import LoopController
from methods.core.transfer import DiscreteTF, FilterState, realise
from plants.base import Plant, guarded_run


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


def closed_loop(plant: Plant, controller: LoopController | DiscreteTF, r: np.ndarray,
                seed: int | None = None) -> LoopData:
    """Simulate the loop of ``plant`` and ``controller`` (a 1-DOF C(z) or a loop controller) on ``r``."""
    lc = controller if isinstance(controller, LoopController) else LoopController(controller)
    r = np.asarray(r, dtype=float)
    compensator = lc.compensator
    fast = compensator is None and lc.reference is None and plant.is_linear
    if fast:
        noise = plant.noise(r.size, seed)
        y, u = _linear_loop(plant, lc.feedback, r, noise)
        plant.reset(seed)
        return LoopData(r=r, u=u, y=y, y_true=y - noise)
    from pipeline.stages.compiled import loop_compiled

    fast_nonlinear = loop_compiled(plant, lc, r, seed)
    if fast_nonlinear is not None:
        u, y, y_true = fast_nonlinear
        return LoopData(r=r, u=u, y=y, y_true=y_true)
    plant.reset(seed)
    ctrl = FilterState(lc.feedback)
    ref = None if lc.reference is None else FilterState(lc.reference)
    n = r.size
    u = np.empty(n)
    y = np.empty(n)
    known = plant.true_output() is not None
    y_true = np.empty(n) if known else None
    done = 0
    with guarded_run(plant, lambda: {"r": r[:done], "u": u[:done], "y": y[:done]}), \
            np.errstate(over="ignore", invalid="ignore"):
        for k in range(n):
            if known:
                y_true[k] = plant.true_output()
            y[k] = plant.output()
            v = ctrl.step(float(r[k]) - y[k]) if ref is None else ref.step(float(r[k])) - ctrl.step(y[k])
            if compensator is not None:
                v = compensator(v)
            u[k] = plant.apply(v)
            done = k + 1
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
    from methods.core.statespace import simulate

    a, b, c = plant.ss
    ac, bc, cc, dc = (np.atleast_2d(np.asarray(m, dtype=float)) for m in realise(controller.num_z, controller.den_z))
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
    out = simulate(big_a, big_b[:, None], out_c, out_d, (r - noise)[:, None])
    return out[:, 0] + noise, out[:, 1]


def open_loop(plant: Plant, u: np.ndarray, seed: int | None = None) -> LoopData:
    """Apply ``u`` to ``plant`` in open loop (the reference column holds ``u`` too)."""
    from pipeline.stages.compiled import loop_compiled

    fast = loop_compiled(plant, None, np.asarray(u, dtype=float), seed)
    if fast is not None:
        return LoopData(r=np.asarray(u, dtype=float), u=fast[0], y=fast[1])
    ua, y = plant.simulate_open_loop(np.asarray(u, dtype=float), seed)
    return LoopData(r=np.asarray(u, dtype=float), u=ua, y=y)


def run_loop(plant: Plant, controller: LoopController | DiscreteTF, r: np.ndarray, seed: int | None,
             n_warm: int = 0) -> LoopData:
    """The closed loop on ``r``, after ``n_warm`` samples at r(0) that are run but not returned."""
    if n_warm <= 0:
        return closed_loop(plant, controller, r, seed)
    full = np.concatenate([np.full(n_warm, r[0]), r])
    d = closed_loop(plant, controller, full, seed)
    return LoopData(r=d.r[n_warm:], u=d.u[n_warm:], y=d.y[n_warm:],
                    y_true=None if d.y_true is None else d.y_true[n_warm:])


def simulate(plant: Plant, tuner: Tuner, r: np.ndarray, seed: int | None) -> tuple[np.ndarray, np.ndarray, float]:
    """The loop of ``plant`` and a per-sample controller ``tuner.step(r, y) -> u``: (u, y, wall time).

    Where a compiled kernel exists for the pair (the USM under FRIT-RLS, with numba installed:
    :mod:`pipeline.stages.compiled`) it runs instead, with the same numbers."""
    from pipeline.stages.compiled import simulate_compiled

    r = np.asarray(r, dtype=float)
    fast = simulate_compiled(plant, tuner, r, seed)
    if fast is not None:
        return fast
    plant.reset(seed)
    step, output, apply = tuner.step, plant.output, plant.apply
    u: list[float] = []
    y: list[float] = []
    keep_u, keep_y = u.append, y.append
    t0 = time.perf_counter()
    with guarded_run(plant, lambda: {"r": r[:len(u)], "u": np.array(u), "y": np.array(y[:len(u)])}):
        for rk in r.tolist():  # (plain floats: a NumPy element costs more than the sample)
            yk = output()
            keep_y(yk)
            keep_u(apply(step(rk, yk)))
    elapsed = time.perf_counter() - t0
    return np.array(u, dtype=float), np.array(y, dtype=float), elapsed

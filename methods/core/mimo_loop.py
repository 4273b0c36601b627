"""The multivariable loop u = C(z)(r − y), y = G(z) u: its state space, poles, step-response matrix and
the figures of each loop (loop-at-a-time margins, coupling, the smallest singular value of I + L).

Loop-at-a-time margins: loop i is opened at the plant's input i with the other loops closed; its
return ratio lᵢ satisfies 1/(1 + lᵢ) = Sᵢᵢ, the i-th diagonal element of the input sensitivity
S = (I + C G)⁻¹, so lᵢ = 1/Sᵢᵢ − 1, and its gain and phase margins are read as for a SISO loop
(:func:`methods.core.analysis.crossover_margins`). They miss simultaneous perturbations of several
channels; min over ω of σ_min(I + L(e^{jω})) (L = C G) covers them: every perturbation of the
inputs smaller than it in norm keeps the loop stable (a small-gain bound, the MIMO robustness figure
stated beside them).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from methods.core.analysis import crossover_margins
from methods.core.mimo import TransferMatrix
from methods.core.statespace import simulate
from methods.core.step import step_figures


@lru_cache(maxsize=16)
def loop_state_space(g: TransferMatrix, c: TransferMatrix) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the closed loop from r to (y, u), G strictly proper, read-only (kept for the
    few loops in use: the poles, step matrix, steady state and runs of one loop share it).

    x⁺ = A x + B u, y = C x;  x_c⁺ = A_c x_c + B_c e, u = C_c x_c + D_c e, e = r − y."""
    a, b, cy, _ = g.state_space()
    ac, bc, cc, dc = c.state_space()
    n, m = a.shape[0], ac.shape[0]
    big_a = np.block([[a - b @ dc @ cy, b @ cc], [-bc @ cy, ac]]) if m else a - b @ dc @ cy
    big_b = np.vstack([b @ dc, bc]) if m else b @ dc
    out_c = np.vstack([np.hstack([cy, np.zeros((cy.shape[0], m))]), np.hstack([-dc @ cy, cc])])
    out_d = np.vstack([np.zeros_like(dc), dc])
    assert big_a.shape == (n + m, n + m)
    for matrix in (big_a, big_b, out_c, out_d):
        matrix.setflags(write=False)
    return big_a, big_b, out_c, out_d


def loop_poles(g: TransferMatrix, c: TransferMatrix) -> np.ndarray:
    return np.linalg.eigvals(loop_state_space(g, c)[0])


def simulate_loop(g: TransferMatrix, c: TransferMatrix, r: np.ndarray,
                  noise: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(y, u) of the loop on references r (N, n), with measurement noise on y if given, from rest."""
    a, b, cc, d = loop_state_space(g, c)
    r = np.asarray(r, dtype=float)
    v = r if noise is None else r - noise  # (the controller sees y + n: e = r − y − n)
    n_out = g.shape[0]
    out = simulate(a, b, cc, d, v)
    y, u = out[:, :n_out], out[:, n_out:]
    return (y if noise is None else y + noise), u


def step_matrix(g: TransferMatrix, c: TransferMatrix, n: int) -> np.ndarray:
    """Y[k, i, j]: output i at sample k after a unit step of reference j at k = 0."""
    a, b, cc, d = loop_state_space(g, c)
    n_out = g.shape[0]
    out = np.empty((n, n_out, n_out))
    for j in range(n_out):
        step = np.zeros((n, n_out))
        step[:, j] = 1.0
        out[:, :, j] = simulate(a, b, cc[:n_out], d[:n_out], step)
    return out


def loop_figures(g: TransferMatrix, c: TransferMatrix, n: int, points: int = 2000,
                 step: np.ndarray | None = None) -> dict[str, float]:
    """The figures of the loop of G and C over a step horizon of ``n`` samples.

    ``closed_loop_stable``, ``closed_loop_pole_radius``; per loop i (1-based, suffix ``_i``) the
    diagonal step figures ``overshoot_pct_i``, ``settling_time_s_i``, ``rise_time_s_i`` against
    the loop's steady state, the loop-at-a-time ``gain_margin_db_i`` and ``phase_margin_deg_i``;
    the coupling ``coupling_ij`` (peak |y_i| after a unit step of r_j, i ≠ j) and its largest,
    ``coupling``; ``min_sv_i_plus_l`` (see the module doc). ``step``: the loop's step matrix over
    the horizon, where the caller has it (:func:`step_matrix`)."""
    poles = loop_poles(g, c)
    radius = float(np.max(np.abs(poles))) if poles.size else 0.0
    out: dict[str, float] = {"closed_loop_stable": float(radius < 1.0), "closed_loop_pole_radius": radius}
    if radius >= 1.0:
        return out
    ts, k = g.ts, g.shape[0]
    y = step_matrix(g, c, n) if step is None else step
    t = np.arange(n) * ts
    final = _steady_state(g, c)
    for i in range(k):
        figs = step_figures(t, y[:, i, i][None, :], final=final[i, i])
        for name in ("overshoot_pct", "settling_time_s", "rise_time_s"):
            if name in figs:
                out[f"{name}_{i + 1}"] = float(figs[name][0])
        for j in range(k):
            if i != j:
                out[f"coupling_{i + 1}{j + 1}"] = float(np.max(np.abs(y[:, i, j])))
    out["coupling"] = max((v for key, v in out.items() if key.startswith("coupling_")), default=0.0)
    nyquist = np.pi / ts
    w = np.logspace(np.log10(nyquist) - 5, np.log10(nyquist * 0.9999), points)
    loop = np.einsum("fij,fjk->fik", c.freqresp(w), g.freqresp(w))  # L = C G at the plant's input
    eye = np.eye(k)
    sens = np.linalg.inv(eye + loop)
    for i in range(k):
        li = 1.0 / sens[:, i, i] - 1.0
        margins = crossover_margins(li, w)
        for name in ("gain_margin_db", "phase_margin_deg"):
            if name in margins:
                out[f"{name}_{i + 1}"] = margins[name]
    out["min_sv_i_plus_l"] = float(np.min(np.linalg.svd(eye + loop, compute_uv=False)))
    return out


def _steady_state(g: TransferMatrix, c: TransferMatrix) -> np.ndarray:
    """The loop's DC gain from r to y (the identity under integral action in every loop)."""
    a, b, cc, d = loop_state_space(g, c)
    k = g.shape[0]
    return cc[:k] @ np.linalg.solve(np.eye(a.shape[0]) - a, b) + d[:k]


def tracking_cost(y: np.ndarray, target: np.ndarray) -> np.ndarray:
    """J per output, Σ_k (y_i − (M r)_i)², shape (n,)."""
    return np.sum((np.asarray(y) - np.asarray(target)) ** 2, axis=0)

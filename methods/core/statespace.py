"""Discrete state-space simulation, x(k+1) = A x(k) + B u(k), y(k) = C x(k) + D u(k), by blocks.

scipy's ``dlsim`` steps the recursion one sample at a time in Python (two matrix products per
sample: about 15 µs, so 75 ms for a 5000-sample loop). Over a block of L samples the recursion
is a fixed linear map of the block's first state and its inputs,

    y(kL + j) = C Aʲ x(kL) + Σ_{i ≤ j} H(j − i) u(kL + i),     H(0) = D, H(i) = C Aⁱ⁻¹ B,
    x((k+1)L) = Aᴸ x(kL) + Σ_i Aᴸ⁻¹⁻ⁱ B u(kL + i),

so a record is N/L matrix-vector steps for the block states and two matrix products for all the
outputs (C Aʲ and Aʲ B by products with A from either side). The sums are those of the recursion
in another order: the outputs agree with ``dlsim`` to rounding (a few ulp of the largest |y| of a
stable loop); an unstable loop diverges to inf/NaN as it does sample by sample.
"""

from __future__ import annotations

import numpy as np

__all__ = ["simulate"]

#: Samples per block: short enough that Aᴸ keeps the growth of an unstable loop within range as
#: long as the sample-by-sample recursion does, long enough that the per-block Python step is rare.
BLOCK = 64


def _power(a: np.ndarray, k: int) -> np.ndarray:
    """Aᵏ: by k products with A for a small state (rounding then accumulates as in the recursion
    itself; squaring loses a digit on poles near the unit circle), by squaring for a large one (a
    long delay line: k products would cost k n³)."""
    if a.shape[0] > BLOCK:
        return np.linalg.matrix_power(a, k)
    out = np.eye(a.shape[0])
    for _ in range(k):
        out = a @ out
    return out


def simulate(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, u: np.ndarray,
             x0: np.ndarray | None = None) -> np.ndarray:
    """The outputs y (N, p) of (A, B, C, D) driven by u (N, q) from x0 (default: rest).

    Parameters
    ----------
    a, b, c, d : ndarray
        A (n, n), B (n, q), C (p, n), D (p, q).
    u : ndarray
        The inputs, (N, q).
    x0 : ndarray, optional
        The initial state (n,).

    Examples
    --------
    >>> a, b, c, d = np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])
    >>> simulate(a, b, c, d, np.ones((4, 1)))[:, 0].tolist()
    [0.0, 1.0, 1.5, 1.75]
    """
    a, b, c, d = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (a, b, c, d))
    u = np.asarray(u, dtype=float).reshape(len(u), -1)
    n_samples, n = u.shape[0], a.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
    if n == 0 or n_samples == 0:
        return u @ d.T
    with np.errstate(over="ignore", invalid="ignore"):  # (an unstable loop overflows as dlsim's does)
        return _blocks(a, b, c, d, u, x)


def _blocks(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, u: np.ndarray, x: np.ndarray) -> np.ndarray:
    """:func:`simulate` of arrays, from the state x (the equations: the module's doc)."""
    n_samples, n = u.shape[0], a.shape[0]
    size = min(BLOCK, n_samples)
    blocks = -(-n_samples // size)
    v = np.zeros((blocks * size, u.shape[1]))
    v[:n_samples] = u  # (zeros after the record: the outputs before them do not depend on them)
    p, q = c.shape[0], b.shape[1]
    c_pow = np.empty((size, p, n))  # C Aʲ and Aʲ B for j < L, by products with A from either side:
    b_pow = np.empty((size, n, q))  # no n × n power but Aᴸ (a long delay line has hundreds of states)
    c_pow[0], b_pow[0] = c, b
    for j in range(1, size):
        c_pow[j], b_pow[j] = c_pow[j - 1] @ a, a @ b_pow[j - 1]
    free = c_pow.reshape(size * p, n)  # C Aʲ stacked, (L p, n)
    markov = np.concatenate([d[None], c @ b_pow[:size - 1]])  # H(0) … H(L − 1), (L, p, q)
    lag = np.arange(size)[:, None] - np.arange(size)[None, :]  # j − i
    toeplitz = np.where((lag >= 0)[:, :, None, None], markov[np.clip(lag, 0, None)], 0.0)  # (L, L, p, q)
    toeplitz = toeplitz.transpose(0, 2, 1, 3).reshape(size * p, size * q)
    drive = b_pow[::-1].transpose(1, 0, 2).reshape(n, size * q)  # Aᴸ⁻¹⁻ⁱ B, (n, L q)
    v = v.reshape(blocks, size * q)
    a_block = _power(a, size)
    forced = v @ drive.T
    starts = np.empty((blocks, n))
    for k in range(blocks):
        starts[k] = x
        x = a_block @ x + forced[k]
    y = starts @ free.T + v @ toeplitz.T  # (blocks, L p)
    return y.reshape(blocks * size, p)[:n_samples]

"""Multivariable (n × n) transfer matrices, experiments and controllers, for the multivariable VRFT.

A transfer matrix is a grid of :class:`~methods.core.transfer.DiscreteTF` (``None`` for a zero
element), rows = outputs, columns = inputs, each element with its own delay. In config it is a list
of rows of ``{num, den}`` (descending powers of s; ``ts`` for z) with an optional ``delay_s`` per
element, discretised at the loop's sampling time (ZOH by default), or ``0`` for a zero element:

>>> g = TransferMatrix.from_config([[{"num": [1], "den": [10, 1], "delay_s": 2}, 0],
...                                 [0, {"num": [2], "den": [5, 1]}]], ts=1.0)
>>> g.shape, g.delays()
((2, 2), [[3, 0], [0, 1]])

A controller is a grid of :class:`~methods.core.controllers.LinearController` (``None`` off the
diagonal of a decentralised one), each element linear in its own parameters, so C(z, θ) is linear
in θ = (θ₁₁, θ₁₂, …, θ₂₁, …), pyvrft's order.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import signal

from methods.core import checks
from methods.core.controllers import LinearController, gains_vector, pid
from methods.core.controllers import basis as basis_controller
from methods.core.errors import ConfigError, DataError
from methods.core.statespace import simulate
from methods.core.transfer import DiscreteTF, tf_from_config

Grid = tuple[tuple[DiscreteTF | None, ...], ...]


@dataclass(frozen=True, eq=False)
class TransferMatrix:
    """G(z): ``rows[i][j]`` from input j to output i (None: zero)."""

    rows: Grid
    ts: float

    @classmethod
    def from_config(cls, rows: Any, ts: float, key: str = "plant.tf", discretisation: str = "zoh") -> TransferMatrix:
        """A transfer matrix from config rows (see the module doc); errors name ``key[i][j]``."""
        if not isinstance(rows, Sequence) or not rows or not all(isinstance(r, Sequence) for r in rows):
            raise ConfigError(key, f"expected a list of rows of transfer functions, got {rows!r}")
        width = len(rows[0])
        if any(len(r) != width for r in rows):
            raise ConfigError(key, f"rows of different lengths {[len(r) for r in rows]}")
        grid = []
        for i, row in enumerate(rows):
            out: list[DiscreteTF | None] = []
            for j, spec in enumerate(row):
                out.append(_element(spec, ts, f"{key}[{i}][{j}]", discretisation))
            grid.append(tuple(out))
        return cls(tuple(grid), float(ts))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), len(self.rows[0])

    def delays(self) -> list[list[int]]:
        """Each element's delay in samples (its relative degree)."""
        return [[0 if g is None else g.relative_degree for g in row] for row in self.rows]

    def filter(self, u: np.ndarray) -> np.ndarray:
        """y = G u from rest, for u of shape (N, inputs): shape (N, outputs)."""
        u = np.asarray(u, dtype=float)
        n_out, n_in = self.shape
        if u.ndim != 2 or u.shape[1] != n_in:
            raise DataError("u", f"expected {n_in} input columns, got shape {u.shape}")
        y = np.zeros((u.shape[0], n_out))
        for i, row in enumerate(self.rows):
            for j, g in enumerate(row):
                if g is not None:
                    y[:, i] += g.filter(u[:, j])
        return y

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """G(e^{jωts}) of shape (F, outputs, inputs)."""
        omega = np.asarray(omega, dtype=float)
        out = np.zeros((omega.size, *self.shape), dtype=complex)
        for i, row in enumerate(self.rows):
            for j, g in enumerate(row):
                if g is not None:
                    out[:, i, j] = g.freqresp(omega)
        return out

    def dcgain(self) -> np.ndarray:
        return np.array([[0.0 if g is None else g.dcgain() for g in row] for row in self.rows])

    def state_space(self) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) of the whole matrix (:func:`stack_state_space`)."""
        return stack_state_space(self.rows)

    @property
    def delay(self) -> int:
        """The smallest delay (samples) of a non-zero element: the whole matrix's relative degree."""
        return min(g.relative_degree for row in self.rows for g in row if g is not None)

    def inverse_filter(self, y: np.ndarray, key: str = "method.reference_model") -> np.ndarray:
        """w with G w = y: for G = z^{-d} G̃, G̃ biproper with an invertible leading matrix D̃, the
        inverse system of G̃ (A − B D̃⁻¹C, B D̃⁻¹, −D̃⁻¹C, D̃⁻¹) run on y from rest, so that w(j) is
        the input at time j − d (as :meth:`methods.core.reference.ReferenceModel.virtual_reference`
        keeps a single M's grid). Refused, naming ``key``, where D̃ is singular (no causal inverse at
        that delay) or the inverse is unstable (zeros of G outside the unit circle)."""
        d = self.delay
        shifted = tuple(tuple(None if g is None else DiscreteTF(g.b[d:], g.a, g.ts) for g in row) for row in self.rows)
        a, b, c, dd = stack_state_space(shifted)
        if np.linalg.cond(dd) > 1e12:
            raise ConfigError(key, f"the leading coefficients of z^{d} M are singular: M has no causal inverse")
        di = np.linalg.inv(dd)
        ai = a - b @ di @ c
        if ai.size and np.max(np.abs(np.linalg.eigvals(ai))) >= 1.0:
            raise ConfigError(key, "M^-1 is unstable: M has transmission zeros on or outside the unit circle")
        if not ai.size:
            return np.asarray(y, dtype=float) @ di.T
        return simulate(ai, b @ di, -di @ c, di, np.asarray(y, dtype=float))


def _element(spec: Any, ts: float, key: str, discretisation: str) -> DiscreteTF | None:
    if spec is None or (isinstance(spec, int | float) and spec == 0):
        return None
    if isinstance(spec, DiscreteTF):
        return spec
    if not hasattr(spec, "get"):
        raise ConfigError(key, f"expected a transfer function {{num, den, delay_s}} or 0, got {spec!r}")
    d = checks.delay_samples(spec.get("delay_s", 0.0) or 0.0, ts, f"{key}.delay_s")
    tf = tf_from_config({k: v for k, v in spec.items() if k != "delay_s"}, ts, key=key, discretisation=discretisation)
    return DiscreteTF(np.concatenate([np.zeros(d), tf.b]), tf.a, ts) if d else tf


def stack_state_space(rows: Sequence[Sequence[DiscreteTF | None]]) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of a grid of SISO transfer functions, realised column by column: the elements
    driven by one input share one realisation over the product of their distinct denominators (a
    controller's PI elements of one error share one integrator; one integrator per element would add
    an uncontrollable mode at z = 1, a pole of no loop)."""
    n_out, n_in = len(rows), len(rows[0])
    blocks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for j in range(n_in):
        column = [(i, g) for i in range(n_out) if (g := rows[i][j]) is not None]
        if not column:
            continue
        monic = [(i, g.num_z / g.den_z[0], g.den_z / g.den_z[0]) for i, g in column]
        same = lambda p, q: p.size == q.size and np.allclose(p, q, rtol=1e-12, atol=1e-14)
        dens: list[np.ndarray] = []
        for _, _, dg in monic:
            if not any(same(d, dg) for d in dens):
                dens.append(dg)
        den = np.array([1.0])
        for d in dens:
            den = np.polymul(den, d)
        nums = np.zeros((n_out, den.size))
        for i, num, dg in monic:
            for d in dens:
                if not same(d, dg):
                    num = np.polymul(num, d)
            nums[i, den.size - num.size:] = num
        blocks.append((j, *_realise_column(nums, den, n_out)))
    size = sum(blk[1].shape[0] for blk in blocks)
    a, b, c, d = np.zeros((size, size)), np.zeros((size, n_in)), np.zeros((n_out, size)), np.zeros((n_out, n_in))
    at = 0
    for j, ae, be, ce, de in blocks:
        k = ae.shape[0]
        a[at:at + k, at:at + k] = ae
        b[at:at + k, j] = be[:, 0]
        c[:, at:at + k] = ce
        d[:, j] = de[:, 0]
        at += k
    return a, b, c, d


def _realise_column(nums: np.ndarray, den: np.ndarray, n_out: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of one input to ``n_out`` outputs over one denominator (controllable canonical form)."""
    if den.size == 1:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((n_out, 0)), nums[:, -1:] / den[0]
    with warnings.catch_warnings():  # (zero leading coefficients of a delayed element's numerator are exact)
        warnings.simplefilter("ignore", signal.BadCoefficients)
        a, b, c, d = signal.tf2ss(nums, den)
    return a, b, c, np.atleast_2d(d).reshape(n_out, 1)


@dataclass(frozen=True, eq=False)
class MIMOExperiment:
    """One multivariable experiment: r, u, y of shape (N, n), sampling time ``ts``; ``y_iv`` the
    outputs of a second experiment with the same inputs and independent noise (instruments)."""

    ts: float
    r: np.ndarray
    u: np.ndarray
    y: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    y_iv: np.ndarray | None = None

    def __post_init__(self) -> None:
        shapes = {name: np.shape(v) for name, v in (("r", self.r), ("u", self.u), ("y", self.y))}
        if len(set(shapes.values())) != 1 or len(shapes["u"]) != 2:
            raise DataError("data", f"r, u and y must have one shape (N, n); got {shapes}")
        for name in ("r", "u", "y"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise DataError("data", f"column {name} holds NaN or inf")

    @property
    def n(self) -> int:
        return int(self.u.shape[0])

    @property
    def channels(self) -> int:
        return int(self.u.shape[1])

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.n) * self.ts


@dataclass(frozen=True, eq=False)
class MIMOController:
    """C(z, θ): ``elements[i][j]`` from error j to input i (None: zero), each linear in its parameters."""

    elements: tuple[tuple[LinearController | None, ...], ...]

    @classmethod
    def of(cls, element: LinearController, n: int, full: bool) -> MIMOController:
        """The same element on the diagonal (decentralised, ``full=False``) or everywhere."""
        return cls(tuple(tuple(element if (full or i == j) else None for j in range(n)) for i in range(n)))

    @property
    def n(self) -> int:
        return len(self.elements)

    @property
    def full(self) -> bool:
        return any(c is not None for i, row in enumerate(self.elements) for j, c in enumerate(row) if i != j)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names with the element's indices: ``KP_11``, ``KI_11``, ``KP_12``, …"""
        return tuple(f"{name}_{i + 1}{j + 1}" for i, row in enumerate(self.elements) for j, c in enumerate(row)
                     if c is not None for name in c.names)

    @property
    def n_params(self) -> int:
        return len(self.names)

    def check_theta(self, theta: Any, key: str = "theta") -> np.ndarray:
        """θ as an array, from a list or named gains (``KP_11`` …), checked as a single loop's."""
        return gains_vector(theta, self.names, key)

    def split(self, theta: np.ndarray) -> list[list[np.ndarray | None]]:
        """θ as one vector per element, in pyvrft's order (row by row)."""
        theta = self.check_theta(theta)
        out, at = [], 0
        for row in self.elements:
            parts: list[np.ndarray | None] = []
            for c in row:
                if c is None:
                    parts.append(None)
                else:
                    parts.append(theta[at:at + c.n_params])
                    at += c.n_params
            out.append(parts)
        return out

    def matrix(self, theta: np.ndarray) -> TransferMatrix:
        """C(z, θ) as a transfer matrix."""
        parts = self.split(theta)
        ts = next(c.ts for row in self.elements for c in row if c is not None)
        return TransferMatrix(tuple(tuple(None if c is None or p is None else c.tf(p)
                                          for c, p in zip(row, prow, strict=True))
                                    for row, prow in zip(self.elements, parts, strict=True)), ts)

    def named(self, theta: np.ndarray) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.names, np.asarray(theta, dtype=float), strict=True)}


def mimo_pid(ts: float, n: int = 2, full: bool = False, form: str = "backward", terms: str = "PI", tau: float = 0.1,
             discretisation: str = "zoh") -> MIMOController:
    """An n × n controller of PID (or PI: ``terms``) elements in one of the papers' forms
    (:func:`methods.core.controllers.pid`): on the diagonal only (decentralised, ``full=False``)
    or in every element (``full=True``)."""
    return _square(pid(ts, form=form, terms=terms, tau=tau, discretisation=discretisation), n, full)


#: The default element basis of ``controller=basis_diagonal | basis_full``: a gain and an integrator (a PI).
DEFAULT_BASIS = ({"num": [1.0], "den": [1.0]}, {"num": [1.0], "den": [1.0, 0.0]})


def mimo_basis(ts: float, n: int = 2, full: bool = False, basis: Sequence[Any] = DEFAULT_BASIS,
               names: Sequence[str] | None = None, discretisation: str = "zoh") -> MIMOController:
    """An n × n controller whose every element is Σ θₗ βₗ(z) over any ``basis`` of transfer functions
    (each ``{num, den}`` or ``{num, den, ts}``, :func:`methods.core.controllers.basis`), on the
    diagonal only or in every element; parameter names ``<name>_ij``."""
    return _square(basis_controller(ts, basis, names, discretisation), n, full)


def _square(element: LinearController, n: int, full: bool) -> MIMOController:
    """``element`` on the diagonal of an n × n controller, or everywhere (``full``)."""
    n = int(n)
    if n < 2:
        raise ConfigError("controller", f"a multivariable controller needs a plant with 2 or more loops, got {n}")
    return MIMOController.of(element, n, bool(full))

"""Multivariable VRFT: the VRFT of Campi, Lecchini and Savaresi (2002) for n × n loops, as the pyvrft
package (Eckhard and Boeira) designs it.

From one open- or closed-loop experiment of an n × n plant, with a diagonal reference model
M = diag(M₁ … Mₙ) and a diagonal data filter L = diag(L₁ … Lₙ), the virtual references
r̄ⱼ = Mⱼ⁻¹ yⱼ give the virtual errors ēⱼ = r̄ⱼ − yⱼ, and θ minimises

    J_V(θ) = Σᵢ Σ_k (Lᵢ uᵢ(k) − Lᵢ Σⱼ Cᵢⱼ(z, θᵢⱼ) ēⱼ(k))²,

linear in θ for Cᵢⱼ = Σ θᵢⱼ,ₗ βₗ: one least-squares problem per plant input i, over the
elements of the controller's row i (only Cᵢᵢ for a decentralised controller). With L diagonal the
rows decouple, and the stacked problem pyvrft solves is these n problems side by side. A full M (a
transfer matrix, coupling wanted in the loop's response) is inverted as one system
(:meth:`methods.core.mimo.TransferMatrix.inverse_filter`); ``m1m`` then filters input i by
Mᵢᵢ(1 − Mᵢᵢ).

The virtual references are on one time grid: with dⱼ the relative degree of Mⱼ and D = max dⱼ,
r̄ⱼ is known on k = −dⱼ … N − 1 − dⱼ (:class:`~methods.core.reference.ReferenceModel`), and every
signal is put on k = −D … N − 1 − D, the plant at rest before time 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from methods.core.bounds import Bounds
from methods.core.errors import ConfigError, DataError
from methods.core.mimo import MIMOController, MIMOExperiment, TransferMatrix
from methods.core.problem import Problem, Regression, check_excitation
from methods.core.reference import ReferenceModel
from methods.core.transfer import DiscreteTF

#: The data filters: ``m1m`` Lᵢ = Mᵢ(1 − Mᵢ), ``none`` Lᵢ = 1.
FILTERS = ("m1m", "none")


class MultivariableVRFT:
    """Multivariable VRFT by least squares (see the module doc).

    Parameters
    ----------
    reference_models : sequence of DiscreteTF
        M₁ … Mₙ, the diagonal of M (stable, with stable inverses).
    filter : {"m1m", "none"}
        The data filter L.
    instrument : {"none", "repeat"}
        ``repeat``: instruments from a second experiment with the same inputs and independent noise
        (``MIMOExperiment.y_iv``): the regressors rebuilt from its virtual errors.
    bounds : mapping, optional
        ``{lb, ub}`` on the gains by name (``KP_11`` …) or as lists, for :meth:`problem`.
    """

    name = "vrft"

    def __init__(self, reference_models: Sequence[DiscreteTF] | TransferMatrix, filter: str = "m1m",
                 instrument: str = "none", bounds: Mapping[str, Any] | None = None):
        if instrument not in ("none", "repeat"):
            raise ConfigError("method.instrument", f"a multivariable plant takes none or repeat, got {instrument!r}")
        self.instrument = instrument
        self.bounds = bounds
        if filter not in FILTERS:
            raise ConfigError("method.filter", f"multivariable VRFT takes {' or '.join(FILTERS)}, got {filter!r}")
        self.full = reference_models if isinstance(reference_models, TransferMatrix) else None
        diagonal = [row[i] for i, row in enumerate(self.full.rows)] if self.full is not None else reference_models
        if any(m is None for m in diagonal):
            raise ConfigError("method.reference_model", "every output needs its own Mii (a non-zero diagonal)")
        self.models = tuple(ReferenceModel(m, key=f"method.reference_model[{i}]") for i, m in enumerate(diagonal))
        if self.full is None:
            for m in self.models:
                m.check_invertible()
        else:  # (the inverse of the whole matrix, checked once, on a single sample)
            self.full.inverse_filter(np.zeros((1, self.full.shape[0])))
        self.filter = filter

    @property
    def models_tf(self) -> tuple[DiscreteTF, ...]:
        """M₁ … Mₙ (of a full M: its diagonal)."""
        return tuple(m.tf for m in self.models)

    def reference_output(self, r: np.ndarray) -> np.ndarray:
        """M r (N, n): the outputs the tuned loop should give on references r."""
        if self.full is not None:
            return self.full.filter(r)
        return np.column_stack([m.tf.filter(r[:, i]) for i, m in enumerate(self.models)])

    def filters(self) -> tuple[DiscreteTF | None, ...]:
        """L₁ … Lₙ (None: no filter)."""
        return tuple(m.tf * m.tf.one_minus() if self.filter == "m1m" else None for m in self.models)

    def virtual_errors(self, y: np.ndarray) -> tuple[np.ndarray, int]:
        """ē (N, n) on the common grid k = −D … N − 1 − D, and D."""
        n_samples, n = y.shape
        if n != len(self.models):
            raise DataError("data", f"{n} outputs for {len(self.models)} reference models")
        if self.full is not None:  # r̄ = M⁻¹ y of the whole matrix, on the grid of its delay
            big_d = self.full.delay
            return self.full.inverse_filter(y) - np.column_stack([on_grid(y[:, j], big_d) for j in range(n)]), big_d
        big_d = max(m.delay for m in self.models)
        out = np.empty_like(y, dtype=float)
        for j, m in enumerate(self.models):
            shift = big_d - m.delay
            r_bar = m.virtual_reference(y[:, j])
            r_bar = np.concatenate([np.zeros(shift), r_bar[: n_samples - shift]])
            out[:, j] = r_bar - on_grid(y[:, j], big_d)
        return out, big_d

    def rows(self, data: MIMOExperiment, controller: MIMOController, y: np.ndarray | None = None
             ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The regression of each plant input i: (Φᵢ, Lᵢ uᵢ), Φᵢ's columns Lᵢ βₗ ēⱼ over row i's
        elements (ē from ``y``, the experiment's own outputs unless given: an instrument's)."""
        if controller.n != data.channels:
            raise ConfigError("controller", f"a {controller.n} × {controller.n} controller for a plant with "
                                            f"{data.channels} inputs and outputs")
        e_bar, big_d = self.virtual_errors(np.asarray(data.y if y is None else y, dtype=float))
        out = []
        for i, (row, lf) in enumerate(zip(controller.elements, self.filters(), strict=True)):
            cols = [c.regressors(e_bar[:, j]) for j, c in enumerate(row) if c is not None]
            if not cols:
                raise ConfigError("controller", f"row {i + 1} of the controller has no element")
            phi = np.concatenate(cols, axis=1)
            target = on_grid(np.asarray(data.u[:, i], dtype=float), big_d)
            if lf is not None:
                phi, target = lf.filter(phi, axis=0), lf.filter(target)
            out.append((phi, target))
        return out

    def tune(self, data: MIMOExperiment, controller: MIMOController) -> np.ndarray:
        """θ in the controller's order (row by row, pyvrft's), one least-squares problem per input."""
        names = controller.names
        theta, at = [], 0
        for phi, target in self.rows(data, controller):
            width = phi.shape[1]
            check_excitation(phi, list(names[at:at + width]), data_key=data.meta.get("source", "data"))
            theta.append(np.linalg.lstsq(phi, target, rcond=None)[0])
            at += width
        return np.concatenate(theta)

    def problem(self, data: MIMOExperiment, controller: MIMOController, theta0: np.ndarray | None = None) -> Problem:
        """J_V as one regression for any solver: the rows of every input stacked, Φ block-diagonal
        (a least-squares solution equals :meth:`tune`'s), with instruments for ``instrument=repeat``
        and the gain box ``bounds`` (CMA-ES and PSO search it, on the same batch cost)."""
        rows = self.rows(data, controller)
        phi, target = _stack(rows)
        z = None
        if self.instrument == "repeat":
            if data.y_iv is None:
                raise DataError("acquire.iv", "instrument=repeat needs a second experiment (y_iv) in the data")
            z = _stack(self.rows(data, controller, data.y_iv))[0]
        names = controller.names
        reg = Regression(phi, target, z, names=names, data_key=data.meta.get("source", "data"))
        bounds = Bounds.from_config(self.bounds, names, key="method.bounds")
        x0 = np.zeros(len(names)) if theta0 is None else np.asarray(theta0, dtype=float)
        if bounds is not None and theta0 is None:
            x0 = np.clip(x0, bounds.lb, bounds.ub)  # (no initial controller: the box's nearest point to 0)
        return Problem(self.name, names, x0, bounds=bounds, regression=reg)

    @staticmethod
    def criterion(problem: Problem, theta: np.ndarray, n_samples: int) -> float:
        """J_V(θ) / N of a :meth:`problem` (its regression's residual over the experiment's N
        samples, every input's rows summed)."""
        assert problem.regression is not None
        res = problem.regression.target - problem.regression.phi @ np.asarray(theta, dtype=float)
        return float(res @ res) / n_samples



def _stack(rows: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Φ block-diagonal (input i's rows in its own parameters' columns) and the targets stacked."""
    width = sum(phi.shape[1] for phi, _ in rows)
    blocks, at = [], 0
    for phi, _ in rows:
        block = np.zeros((phi.shape[0], width))
        block[:, at:at + phi.shape[1]] = phi
        blocks.append(block)
        at += phi.shape[1]
    return np.vstack(blocks), np.concatenate([t for _, t in rows])


def on_grid(x: np.ndarray, big_d: int) -> np.ndarray:
    """``x`` on the grid k = −D … N − 1 − D: D zeros (rest before time 0), then x(0 … N − 1 − D)."""
    return np.concatenate([np.zeros(big_d), x[: x.size - big_d]])

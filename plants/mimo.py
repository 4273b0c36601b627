"""Multivariable linear plants: any transfer matrix with delays, the Wood–Berry column and the
quadruple tank.

* **Wood–Berry** (R. K. Wood and M. W. Berry, "Terminal composition control of a binary distillation
  column", Chemical Engineering Science 28, 1973): top and bottom methanol compositions (mol %)
  against reflux and steam flows (lb/min), time in minutes::

      G(s) = [ 12.8 e^{-s}/(16.7s + 1)    −18.9 e^{-3s}/(21s + 1)   ]
             [  6.6 e^{-7s}/(10.9s + 1)   −19.4 e^{-3s}/(14.4s + 1) ]

  sampled at 1 min by default (every delay a whole number of samples).
* **Quadruple tank** (K. H. Johansson, "The quadruple-tank process: a multivariable laboratory
  process with an adjustable zero", IEEE Transactions on Control Systems Technology 8(3), 2000):
  the levels of the two lower tanks (as the sensors' voltages, k_c h) against the two pump voltages,
  linearised at an operating point; the valves' split γ₁, γ₂ places the multivariable zero in the
  left (``phase="minimum"``, P₋: γ₁ + γ₂ = 1.3) or right half plane (``"nonminimum"``, P₊: 0.77)::

      G(s) = [ γ₁c₁/(1 + sT₁)                  (1 − γ₂)c₁/((1 + sT₃)(1 + sT₁)) ]
             [ (1 − γ₁)c₂/((1 + sT₄)(1 + sT₂))  γ₂c₂/(1 + sT₂)                 ]

  with Tᵢ = (Aᵢ/aᵢ)√(2h⁰ᵢ/g) and cᵢ = Tᵢkᵢk_c/Aᵢ from the paper's tank areas, outlets, pump gains
  and levels (its Tables I and II; T = 62, 90, 23, 30 s at P₋ and 63, 91, 39, 56 s at P₊).

Each output has measurement noise from its own random stream (``noise_std``: one value for all or
one per output).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.mimo import TransferMatrix
from methods.core.mimo_loop import simulate_loop


class MIMOPlant:
    """A linear n × n plant G(z) with white measurement noise on each output.

    Parameters
    ----------
    tf : list of rows, or TransferMatrix
        G as config rows (:meth:`methods.core.mimo.TransferMatrix.from_config`): ``{num, den}`` in s,
        ``delay_s`` per element, ``0`` for a zero element.
    sample_time : float
    noise_std : float or list of float
        Standard deviation of each output's noise.
    seed : int or None
    discretisation : str
    """

    def __init__(self, tf: Any, sample_time: float = 1.0, noise_std: float | Sequence[float] = 0.0,
                 seed: int | None = 0, discretisation: str = "zoh", name: str = "tf_mimo",
                 output_names: Sequence[str] | None = None, input_names: Sequence[str] | None = None,
                 time_unit: str = "s"):
        self.name = str(name)
        self.sample_time = checks.positive(sample_time, "plant.sample_time", unit="seconds")
        self.model = tf if isinstance(tf, TransferMatrix) else \
            TransferMatrix.from_config(tf, self.sample_time, key="plant.tf", discretisation=discretisation)
        n_out, n_in = self.model.shape
        if n_out != n_in:
            raise ConfigError("plant.tf", f"the plant must be square (as many inputs as outputs), got {n_out} × {n_in}")
        if any(g is not None and g.relative_degree < 1 for row in self.model.rows for g in row):
            raise ConfigError("plant.tf", "the plant must be strictly proper (every element at least one sample late)")
        std = np.broadcast_to(np.asarray(noise_std, dtype=float), (n_out,)) if np.ndim(noise_std) == 0 \
            else np.asarray(noise_std, dtype=float)
        if std.shape != (n_out,) or not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ConfigError("plant.noise_std", f"expected one non-negative value or {n_out}, got {noise_std!r}")
        self.noise_std = std.copy()
        self.seed = None if seed is None else int(seed)
        self.output_names = tuple(output_names or (f"y{i + 1}" for i in range(n_out)))
        self.input_names = tuple(input_names or (f"u{i + 1}" for i in range(n_in)))
        self.time_unit = time_unit

    @property
    def n(self) -> int:
        return self.model.shape[0]

    def linear_model(self) -> TransferMatrix:
        return self.model

    def noise(self, n_samples: int, seed: int | np.random.SeedSequence | None = None) -> np.ndarray:
        """Measurement noise (N, n): output i from the i-th stream spawned from the seed."""
        seed = self.seed if seed is None else seed
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        cols = [np.random.default_rng(s).standard_normal(n_samples) * sd
                for s, sd in zip(seq.spawn(self.n), self.noise_std, strict=True)]
        return np.column_stack(cols)

    def open_loop(self, u: np.ndarray, seed: int | np.random.SeedSequence | None = None) -> np.ndarray:
        """Measured outputs (N, n) for inputs u (N, n), from rest."""
        u = np.asarray(u, dtype=float)
        return self.model.filter(u) + self.noise(u.shape[0], seed)

    def closed_loop(self, controller: TransferMatrix, r: np.ndarray, seed: int | np.random.SeedSequence | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(y, u) of the loop u = C (r − y_measured) on references r (N, n), from rest."""
        r = np.asarray(r, dtype=float)
        return simulate_loop(self.model, controller, r, self.noise(r.shape[0], seed))


def wood_berry(sample_time: float = 1.0, noise_std: float | Sequence[float] = 0.02, seed: int | None = 0) -> MIMOPlant:
    """The Wood–Berry distillation column (module doc), time in minutes."""
    rows = [[{"num": [12.8], "den": [16.7, 1.0], "delay_s": 1.0}, {"num": [-18.9], "den": [21.0, 1.0], "delay_s": 3.0}],
            [{"num": [6.6], "den": [10.9, 1.0], "delay_s": 7.0}, {"num": [-19.4], "den": [14.4, 1.0], "delay_s": 3.0}]]
    return MIMOPlant(rows, sample_time, noise_std, seed, name="wood_berry", time_unit="min",
                     output_names=("x_top", "x_bottom"), input_names=("reflux", "steam"))


#: The quadruple tank's constants (Johansson 2000, Table I): areas (cm²), outlets (cm²), k_c (V/cm), g (cm/s²).
TANK = {"area": (28.0, 32.0, 28.0, 32.0), "outlet": (0.071, 0.057, 0.071, 0.057), "kc": 0.5, "g": 981.0}
#: Its operating points (Table II): levels h⁰ (cm), pump gains k (cm³/Vs), valve splits γ.
OPERATING_POINTS = {
    "minimum": {"levels": (12.4, 12.7, 1.8, 1.4), "pump_gain": (3.33, 3.35), "gamma": (0.70, 0.60)},
    "nonminimum": {"levels": (12.6, 13.0, 4.8, 4.9), "pump_gain": (3.14, 3.29), "gamma": (0.43, 0.34)},
}


def tank_time_constants(levels: Sequence[float]) -> np.ndarray:
    """Tᵢ = (Aᵢ/aᵢ) √(2 h⁰ᵢ / g) of the four tanks (s)."""
    area, outlet = np.array(TANK["area"]), np.array(TANK["outlet"])
    return area / outlet * np.sqrt(2 * np.asarray(levels, dtype=float) / TANK["g"])


def quadruple_tank(phase: str = "minimum", sample_time: float = 1.0, noise_std: float | Sequence[float] = 0.01,
                   seed: int | None = 0) -> MIMOPlant:
    """The quadruple tank linearised at P₋ (``minimum``) or P₊ (``nonminimum``) (module doc)."""
    if phase not in OPERATING_POINTS:
        raise ConfigError("plant.phase", f"expected one of {', '.join(OPERATING_POINTS)}, got {phase!r}")
    op = OPERATING_POINTS[phase]
    t1, t2, t3, t4 = tank_time_constants(op["levels"])
    (k1, k2), (g1, g2), kc = op["pump_gain"], op["gamma"], TANK["kc"]
    c1, c2 = t1 * k1 * kc / TANK["area"][0], t2 * k2 * kc / TANK["area"][1]
    lag = lambda *tau: np.polymul(*[[t, 1.0] for t in tau]).tolist() if len(tau) > 1 else [tau[0], 1.0]
    rows = [[{"num": [g1 * c1], "den": lag(t1)}, {"num": [(1 - g2) * c1], "den": lag(t3, t1)}],
            [{"num": [(1 - g1) * c2], "den": lag(t4, t2)}, {"num": [g2 * c2], "den": lag(t2)}]]
    return MIMOPlant(rows, sample_time, noise_std, seed, name=f"quadruple_tank ({phase} phase)",
                     output_names=("level1", "level2"), input_names=("pump1", "pump2"))

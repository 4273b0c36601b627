"""The interface every optimiser shares (DESIGN.md, "Contracts").

Population optimisers minimise a **batch** cost: a function from a population array of shape (P, n)
to costs of shape (P,), within bounds, from x0, with a seed. They return an :class:`OptimResult`
with the best point, its cost, the number of evaluations and the best cost per iteration.
A failed candidate must get a finite penalty from the cost, never NaN; :func:`finite_costs`
enforces it.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from methods.errors import ConfigError

log = logging.getLogger(__name__)

BatchCost = Callable[[np.ndarray], np.ndarray]
Progress = Callable[[int, float], None]

#: Cost given to a candidate whose cost is NaN or infinite.
PENALTY = 1e30


@dataclass(frozen=True)
class Bounds:
    """Box constraints lb ≤ x ≤ ub (either may be ±inf)."""

    lb: np.ndarray
    ub: np.ndarray

    def __post_init__(self) -> None:
        bad = np.flatnonzero(self.lb > self.ub)
        if bad.size:
            i = int(bad[0])
            raise ConfigError("bounds", f"lb > ub for parameter {i}: {self.lb[i]} > {self.ub[i]}")

    @property
    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.lb)) and np.all(np.isfinite(self.ub)))

    def contains(self, x: np.ndarray) -> bool:
        return bool(np.all(x >= self.lb) and np.all(x <= self.ub))

    @classmethod
    def from_config(cls, spec: Mapping[str, Any] | None, names: Sequence[str], key: str = "bounds") -> "Bounds | None":
        """Bounds from ``{lb, ub}``, each a list (one value per name) or a name→value map.

        Missing names in a map are unbounded on that side.
        """
        if spec is None:
            return None
        if not isinstance(spec, Mapping):
            raise ConfigError(key, f"expected {{lb: ..., ub: ...}}, got {spec!r}")
        unknown = set(spec) - {"lb", "ub"}
        if unknown:
            raise ConfigError(key, f"unknown entries {sorted(unknown)}; expected lb and ub")
        n = len(names)
        sides = {}
        for side, default in (("lb", -np.inf), ("ub", np.inf)):
            v = spec.get(side)
            k = f"{key}.{side}"
            if v is None:
                arr = np.full(n, default)
            elif isinstance(v, Mapping):
                extra = [name for name in v if name not in names]
                if extra:
                    raise ConfigError(k, f"unknown parameter(s) {extra}; parameters are {list(names)}")
                arr = np.array([_number(v.get(name, default), f"{k}.{name}") for name in names])
            else:
                vals = list(v) if not isinstance(v, (str, bytes)) and np.ndim(v) else None
                if vals is None or len(vals) != n:
                    raise ConfigError(k, f"expected {n} values ({', '.join(names)}), got {v!r}")
                arr = np.array([_number(x, f"{k}[{i}]") for i, x in enumerate(vals)])
            sides[side] = arr
        lb, ub = sides["lb"], sides["ub"]
        bad = np.flatnonzero(lb > ub)
        if bad.size:
            i = int(bad[0])
            raise ConfigError(key, f"lb > ub for {names[i]}: {lb[i]} > {ub[i]}")
        return cls(lb, ub)


def interval(value, key: str, what: str = "[lo, hi]") -> tuple[float, float]:
    """A ``[lo, hi]`` pair from config with lo ≤ hi (one-line errors naming ``key``)."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(key, f"expected {what}, got {value!r}") from None
    if lo > hi:
        raise ConfigError(key, f"lb > ub: {lo} > {hi}")
    return lo, hi


def _number(v, key) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ConfigError(key, f"expected a number, got {v!r}") from None
    if np.isnan(x):
        raise ConfigError(key, "bound is NaN")
    return x


@dataclass(frozen=True, eq=False)
class OptimResult:
    """Outcome of one optimisation.

    Attributes
    ----------
    x : ndarray
        Best point found.
    cost : float
        Its cost.
    n_evals : int
        Number of cost evaluations (candidates).
    history : ndarray
        Best cost so far after each iteration.
    n_iter : int
        Iterations (generations) run.
    message : str
        Why it stopped.
    """

    x: np.ndarray
    cost: float
    n_evals: int
    history: np.ndarray
    n_iter: int
    message: str = ""
    extras: dict = field(default_factory=dict)


def finite_costs(costs: np.ndarray) -> np.ndarray:
    """Costs with NaN and ±inf replaced by :data:`PENALTY` (DESIGN.md contract)."""
    c = np.asarray(costs, dtype=float).reshape(-1)
    return np.where(np.isfinite(c), c, PENALTY)


class ProgressLog:
    """Collects the best cost per iteration and reports it to a callback at most every ``every_s``."""

    def __init__(self, callback: Progress | None, every_s: float = 1.0, name: str = "optimiser"):
        self.callback = callback
        self.every_s = every_s
        self.name = name
        self.history: list[float] = []
        self._last = time.perf_counter()

    def __call__(self, best: float) -> None:
        self.history.append(float(best))
        now = time.perf_counter()
        if now - self._last >= self.every_s:
            self._last = now
            log.info("%s iteration %d: best cost %.6g", self.name, len(self.history), best)
        if self.callback is not None:
            self.callback(len(self.history), float(best))

    def done(self) -> np.ndarray:
        if self.history:
            log.info("%s finished after %d iterations: best cost %.6g", self.name, len(self.history), self.history[-1])
        return np.asarray(self.history)


class Optimiser(ABC):
    """A population optimiser of a batch cost.

    Parameters
    ----------
    seed : int
        Seed of the optimiser's random numbers; the same seed gives the same result.
    """

    name = "optimiser"

    def __init__(self, seed: int = 0):
        self.seed = int(seed)

    @abstractmethod
    def minimize(self, cost: BatchCost, x0: np.ndarray, bounds: Bounds | None,
                 progress: Progress | None = None) -> OptimResult:
        """Minimise ``cost`` from ``x0`` within ``bounds``."""

    @staticmethod
    def check_start(x0: np.ndarray, bounds: Bounds | None, key: str = "x0") -> None:
        if bounds is not None and not bounds.contains(x0):
            out = np.flatnonzero((x0 < bounds.lb) | (x0 > bounds.ub))
            raise ConfigError(key, f"initial point {np.asarray(x0).tolist()} lies outside the bounds "
                                   f"(component {int(out[0])}: lb={bounds.lb[out[0]]}, ub={bounds.ub[out[0]]})")

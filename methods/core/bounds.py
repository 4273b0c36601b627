"""Box constraints lb ≤ x ≤ ub on named parameters, from config.

>>> b = Bounds.from_config({"lb": {"KP": 0.0}, "ub": [2.0, 1.0]}, ["KP", "KI"])
>>> b.lb.tolist(), b.ub.tolist()
([0.0, -inf], [2.0, 1.0])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from methods.core.errors import ConfigError


@dataclass(frozen=True, eq=False)
class Bounds:
    """Box constraints lb ≤ x ≤ ub (either side may be ±inf; lb = ub fixes a parameter)."""

    lb: np.ndarray
    ub: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "lb", np.asarray(self.lb, dtype=float))
        object.__setattr__(self, "ub", np.asarray(self.ub, dtype=float))
        bad = np.flatnonzero(self.lb > self.ub)
        if bad.size:
            i = int(bad[0])
            raise ConfigError("bounds", f"lb > ub for parameter {i}: {self.lb[i]} > {self.ub[i]}")

    @property
    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.lb)) and np.all(np.isfinite(self.ub)))

    @property
    def active(self) -> bool:
        """True if any side of any parameter is finite (the box constrains something)."""
        return bool(np.any(np.isfinite(self.lb)) or np.any(np.isfinite(self.ub)))

    @property
    def fixed(self) -> np.ndarray:
        """Mask of the parameters with lb = ub (fixed, not searched)."""
        return self.lb == self.ub

    def contains(self, x: np.ndarray) -> bool:
        return bool(np.all(x >= self.lb) and np.all(x <= self.ub))

    def subset(self, mask: np.ndarray) -> Bounds:
        return Bounds(self.lb[mask], self.ub[mask])

    def append(self, lo: float, hi: float) -> Bounds:
        """These bounds with one more parameter in [lo, hi]."""
        return Bounds(np.append(self.lb, lo), np.append(self.ub, hi))

    @classmethod
    def from_config(cls, spec: Mapping[str, Any] | None, names: Sequence[str], key: str = "bounds") -> Bounds | None:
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

"""The data of one experiment, as every stage after ``acquire`` sees it."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from methods.core.errors import DataError


@dataclass(frozen=True, eq=False)
class Experiment:
    """Sampled input/output data of one (possibly repeated) experiment.

    Parameters
    ----------
    ts : float
        Sampling time (s).
    t, r, u, y : ndarray, shape (N,)
        Time, reference, plant input and measured output.
    y_iv : ndarray or None
        Output of a second experiment with the same input and independent noise, for instruments.
    meta : dict
        Plant name, loop (closed/open), operating point, repeat count, source file, ...
    u_runs, y_runs : ndarray (R, N), optional
        Every run of a repeated experiment (u, y hold the first); the ``average_repeats`` prefilter
        step replaces u, y by their time-synchronous average.
    y_true : ndarray (N,), optional
        A simulated experiment's output without measurement noise and sensor quantisation (the
        average over the runs when repeated). Only the validate stage reads it, to judge the initial
        loop as it judges the tuned one; methods see the measured data alone.
    """

    ts: float
    t: np.ndarray
    r: np.ndarray
    u: np.ndarray
    y: np.ndarray
    y_iv: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    u_runs: np.ndarray | None = None
    y_runs: np.ndarray | None = None
    y_true: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.t.size
        for name in ("r", "u", "y", "y_iv", "y_true"):
            v = getattr(self, name)
            if v is None:
                continue
            if v.ndim != 1 or v.size != n:
                raise DataError(self.meta.get("source", name), f"column {name} has shape {v.shape}, expected ({n},)")
            if not np.all(np.isfinite(v)):
                bad = int(np.flatnonzero(~np.isfinite(v))[0])
                raise DataError(self.meta.get("source", name), f"column {name} has a non-finite value at sample {bad}")

    @property
    def n(self) -> int:
        return int(self.t.size)

    def average(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, y) averaged over the runs of a repeated experiment (time-synchronous); u, y otherwise."""
        if self.u_runs is None or self.y_runs is None:
            return self.u, self.y
        return self.u_runs.mean(axis=0), self.y_runs.mean(axis=0)

    def with_(self, **changes: Any) -> Experiment:
        """A copy with some fields replaced."""
        return replace(self, **changes)

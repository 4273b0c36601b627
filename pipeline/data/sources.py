"""Data sources: the reference (closed loop) or input (open loop) of the initial experiment.

Each source is configured by one YAML file in ``conf/data/`` and builds its signal on the time grid
of the plant with :meth:`Signal.generate`.

>>> s = Step(amplitude=2.0, start=0.02, duration=0.05)
>>> s.generate(0.01)[1]
array([0., 0., 2., 2., 2.])
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.step import step_index
from methods.core.transfer import DiscreteTF, tf_from_config
from pipeline.data.files import MAX_LEVEL, read_columns, sample_time


@dataclass(frozen=True)
class Signal(ABC):
    """Base of all data sources.

    Parameters
    ----------
    amplitude : float
        Amplitude of the signal (step height, sine amplitude, square half peak-to-peak, ...).
    duration : float
        Length of the experiment in seconds; N = round(duration / ts) samples.
    start : float
        Time before which the signal equals ``offset``.
    offset : float
        Constant added to the whole signal (an operating point).
    filter : mapping, optional
        A transfer function the signal (about its offset) is filtered with, e.g. the reference
        filter 0.1/(1 − 0.9z⁻¹) of the V-Tiger DC-motor experiment: ``{num: [0.1, 0], den: [1, -0.9], ts: 0.01}``.
    """

    amplitude: float = 1.0
    duration: float = 30.0
    start: float = 0.0
    offset: float = 0.0
    filter: Any = None
    name = "signal"
    #: True if a step-response metric (overshoot, settling time) applies to this reference.
    is_step = False

    def __post_init__(self) -> None:
        _levels(self)
        checks.positive(self.duration, "duration", unit="seconds")
        checks.nonnegative(self.start, "start", unit="seconds")

    def time(self, ts: float) -> np.ndarray:
        samples = self.duration / ts
        checks.samples(samples, "duration", f"{self.duration:g} s at a sampling time of {ts:g} s is {samples:.3g} "
                                            "samples")
        n = int(round(samples))
        if n < 2:
            raise ConfigError("duration", f"{self.duration} s is shorter than two samples of {ts} s")
        return np.arange(n) * ts

    @abstractmethod
    def generate(self, ts: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (t, signal) sampled at ``ts``."""

    def sampled(self, ts: float, key: str = "data") -> tuple[np.ndarray, np.ndarray]:
        """:meth:`generate`, its errors named under the config key ``key`` (``data.duration: …``)."""
        try:
            return self.generate(ts)
        except ConfigError as err:
            raise err.within(key) from None

    def step_time(self, t: np.ndarray, x: np.ndarray) -> float:
        """When a step-like signal steps (its ``start``)."""
        return float(self.start)

    @property
    def may_be_step(self) -> bool:
        """Whether the signal can be a step (known before it is generated)."""
        return bool(self.is_step)


@dataclass(frozen=True)
class Waveform(Signal):
    """A signal given by its shape after ``start``: ``offset + filter(shape(t − start))``."""

    def generate(self, ts: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (t, signal) sampled at ``ts``."""
        t = self.time(ts)
        if self.start >= t[-1] + ts / 2:
            raise ConfigError("start", f"{self.start:g} s is not before the end of the experiment "
                                       f"(data.duration={self.duration:g} s): the signal would never start")
        tau = t - self.start
        on = tau >= -1e-9 * ts
        x = np.where(on, self.shape(np.maximum(tau, 0.0), ts), 0.0)
        if self.filter is not None:
            x = _signal_filter(self.filter, ts).filter(x)
        return t, self.offset + x

    @abstractmethod
    def shape(self, tau: np.ndarray, ts: float) -> np.ndarray:
        """The signal at the times ``tau`` since ``start`` (before the offset and the filter)."""


@dataclass(frozen=True)
class Step(Waveform):
    """A step of height ``amplitude`` at ``start``."""

    name = "step"
    is_step = True

    def shape(self, tau, ts):
        return np.full(tau.shape, float(self.amplitude))


def _levels(signal: Signal) -> None:
    """``amplitude`` and ``offset``: finite numbers within ±:data:`~pipeline.data.files.MAX_LEVEL`."""
    for key in ("amplitude", "offset"):
        v = checks.number(getattr(signal, key), key)
        if abs(v) > MAX_LEVEL:
            raise ConfigError(key, f"{v:g} is beyond ±{MAX_LEVEL:g}: the simulation would overflow (rescale the units)")


def _signal_filter(spec: Any, ts: float) -> DiscreteTF:
    """A data source's ``filter``: a stable transfer function."""
    f = tf_from_config(spec, ts, key="filter")
    if not f.is_stable():
        raise ConfigError("filter", f"the filter is unstable (pole radius {float(np.max(np.abs(f.poles))):.4g}): "
                                    "the signal would grow without bound")
    return f


@dataclass(frozen=True)
class Sinusoid(Waveform):
    """``amplitude · sin(2π τ / period + phase)`` (phase in degrees); the defaults are Case 1 of the
    M-VRFT-D paper (15°, 2 s, N = 2000 at 1 ms)."""

    amplitude: float = 15.0
    duration: float = 2.0
    period: float = 2.0
    phase: float = 0.0
    name = "sinusoid"

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.positive(self.period, "period", unit="seconds")

    def shape(self, tau, ts):
        return self.amplitude * np.sin(2 * np.pi * tau / self.period + np.deg2rad(self.phase))


@dataclass(frozen=True)
class Square(Waveform):
    """A square wave between ``+amplitude`` and ``-amplitude`` (``+`` first) of ``period``."""

    period: float = 10.0
    name = "square"
    may_be_step = True  # (its edges are steps: V-Tiger uses one)

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.positive(self.period, "period", unit="seconds")

    def shape(self, tau, ts):
        # Count whole samples so that the edges do not jitter with floating-point time.
        half = self.period / 2
        k = np.floor(tau / half + 1e-9).astype(int)
        return self.amplitude * np.where(k % 2 == 0, 1.0, -1.0)


@dataclass(frozen=True)
class PRBS(Waveform):
    """A pseudo-random binary sequence ±amplitude, held for ``hold`` samples, from ``seed`` (a number or,
    in the pipeline, the run's data stream :meth:`methods.core.seeds.Streams.data`)."""

    hold: int = 10
    seed: int | np.random.SeedSequence = 0
    name = "prbs"

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.whole(self.hold, "hold", 1, unit="samples")

    def shape(self, tau, ts):
        rng = np.random.default_rng(self.seed)
        n_bits = tau.size // self.hold + 1
        bits = rng.integers(0, 2, n_bits) * 2.0 - 1.0
        return self.amplitude * np.repeat(bits, self.hold)[: tau.size]


@dataclass(frozen=True)
class WhiteNoise(Waveform):
    """Gaussian white noise of standard deviation ``amplitude``, from ``seed`` (as for :class:`PRBS`)."""

    seed: int | np.random.SeedSequence = 0
    name = "white_noise"

    def shape(self, tau, ts):
        return self.amplitude * np.random.default_rng(self.seed).standard_normal(tau.size)


@dataclass(frozen=True)
class FileSignal(Signal):
    """A column of a CSV file (with a time column ``t``) replayed as the reference (closed loop) or
    the input (open loop) of a simulated plant: a logged input or reference played into any plant.

    Parameters
    ----------
    path : str
        The CSV file; relative paths are taken from the folder the pipeline was launched in.
    column : str
        The column to replay (``r`` by default; ``u`` replays a logged input with ``acquire.loop=open``).
    resample : bool
        Interpolate (linearly) onto the plant's sampling time when the file's differs; False: refuse.
    amplitude : float
        A factor on the column. ``start`` delays it (the signal is ``offset`` before), ``duration``
        (null: the whole file after ``start``) cuts it; ``offset`` is added; ``filter`` filters it as
        for every data source. A step-like column is judged as a step.
    """

    path: str | None = None
    column: str = "r"
    resample: bool = False
    duration: float | None = None
    name = "file"

    def __post_init__(self) -> None:
        if not self.path:
            raise ConfigError("path", "no data file given (set data.path=<file.csv>)")
        checks.text(self.path, "path")
        _levels(self)
        checks.optional(checks.positive, self.duration, "duration", unit="seconds")
        checks.nonnegative(self.start, "start", unit="seconds")
        checks.text(self.column, "column")
        checks.boolean(self.resample, "resample")

    def _column(self) -> tuple[np.ndarray, np.ndarray, str]:
        """The time column and the replayed one (read by :func:`~pipeline.data.files.read_columns`)."""
        path = Path(self.path).resolve()
        key = str(path)
        cols = read_columns(path, ("t", self.column))
        t = cols["t"]
        sample_time(t, key)
        return t - t[0], cols[self.column], key

    def generate(self, ts: float) -> tuple[np.ndarray, np.ndarray]:
        t_file, x, key = self._column()
        ts_file = float(np.median(np.diff(t_file)))
        if not np.isclose(ts_file, ts, rtol=1e-6, atol=0):
            if not self.resample:
                raise ConfigError(key, f"sampled at {ts_file:g} s but the plant runs at {ts:g} s: set "
                                       "data.resample=true to interpolate it onto the plant's time grid")
            t_new = np.arange(int(np.floor(t_file[-1] / ts + 1e-9)) + 1) * ts
            x, t_file = np.interp(t_new, t_file, x), t_new
        lead = self.start / ts  # (before start the signal is its offset, as for every source)
        checks.samples(lead + x.size, "start", f"{self.start:g} s before the file's {x.size:,} samples are "
                                               f"{lead + x.size:.3g} samples")
        lead = int(round(lead))
        if self.duration is not None:
            n = int(round(self.duration / ts))
            if n > lead + x.size:
                raise ConfigError("duration", f"{self.duration:g} s is longer than the file's {x.size * ts:g} s"
                                              + (f" after data.start={self.start:g} s" if lead else ""))
            if n <= lead:
                raise ConfigError("start", f"{self.start:g} s is not before the end of the experiment "
                                           f"(data.duration={self.duration:g} s): the file would never play")
            x = x[:n - lead]
        x = np.concatenate([np.zeros(lead), self.amplitude * x])
        if self.filter is not None:
            x = _signal_filter(self.filter, ts).filter(x)
        x = self.offset + x
        object.__setattr__(self, "_signal", x)
        return np.arange(x.size) * ts, x

    may_be_step = True  # (decided when the file is read)

    @property
    def is_step(self) -> bool:  # type: ignore[override]
        """True when the replayed column is step-like (at rest, one change that settles)."""
        x = getattr(self, "_signal", None)
        return x is not None and step_index(x) is not None

    def step_time(self, t: np.ndarray, x: np.ndarray) -> float:
        k = step_index(x)
        return float(t[k]) if k else 0.0

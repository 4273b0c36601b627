"""The prefilter stage: named steps that turn raw data into what a method consumes.

A method's config lists its steps in ``method.prefilter``, each a name or ``{name: ..., <options>}``:

* ``remove_offset``: subtract the operating point (the mean of the first ``samples`` samples of
  r, u and y; the data must start in steady state);
* ``lowpass``: the same causal Butterworth filter (``order``, ``cutoff_hz``) on r, u and y, which
  keeps the input/output relation of a linear plant;
* ``average_repeats``: the time-synchronous average of the runs of a repeated experiment
  (``acquire.repeats``), as the V-Tiger paper's DC-motor experiment averages 50.

A new step is a function ``(Experiment, **options) -> Experiment`` added to :data:`STEPS`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import signal

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment

Step = Callable[..., Experiment]


def remove_offset(exp: Experiment, samples: int = 1) -> Experiment:
    """Subtract the operating point estimated from the first ``samples`` samples."""
    checks.whole(samples, "samples", 1, exp.n)
    ops = {k: float(np.mean(getattr(exp, k)[:samples])) for k in ("r", "u", "y")}
    meta = dict(exp.meta, operating_point=ops)
    y_iv = None if exp.y_iv is None else exp.y_iv - float(np.mean(exp.y_iv[:samples]))
    y_true = None if exp.y_true is None else exp.y_true - ops["y"]
    return exp.with_(r=exp.r - ops["r"], u=exp.u - ops["u"], y=exp.y - ops["y"], y_iv=y_iv, y_true=y_true, meta=meta)


def _nyquist(cutoff_hz: float, ts: float) -> float:
    """The Nyquist frequency of ``ts``, with ``cutoff_hz`` checked to lie below it."""
    nyq = 0.5 / ts
    if not 0 < cutoff_hz < nyq:
        raise ConfigError("cutoff_hz", f"must lie in (0, {nyq:g}) Hz, got {cutoff_hz}")
    return nyq


def lowpass(exp: Experiment, cutoff_hz: float, order: int = 2) -> Experiment:
    """Filter r, u, y (and y_iv) with one causal Butterworth low-pass filter."""
    nyq = _nyquist(cutoff_hz, exp.ts)
    b, a = signal.butter(int(order), cutoff_hz / nyq)
    f = lambda x: None if x is None else signal.lfilter(b, a, x)
    return exp.with_(r=f(exp.r), u=f(exp.u), y=f(exp.y), y_iv=f(exp.y_iv), y_true=f(exp.y_true))


NOT_REPEATED = "average_repeats needs a repeated experiment (acquire.repeats > 1)"


def average_repeats(exp: Experiment) -> Experiment:
    """Time-synchronous average of the repeated runs (the noise falls as 1/√R)."""
    if exp.u_runs is None or exp.y_runs is None:
        raise ConfigError("", NOT_REPEATED)
    meta = dict(exp.meta, averaged_runs=int(exp.y_runs.shape[0]))
    u, y = exp.average()
    return exp.with_(u=u, y=y, meta=meta)


STEPS: dict[str, Step] = {"remove_offset": remove_offset, "lowpass": lowpass, "average_repeats": average_repeats}


def _parsed(steps: Sequence[Any] | None) -> list[tuple[str, str, dict[str, Any]]]:
    """The steps as (config key, name, options), each name a known step."""
    out = []
    for i, spec in enumerate(steps or ()):
        key = f"method.prefilter[{i}]"
        if isinstance(spec, str):
            name, options = spec, {}
        elif isinstance(spec, Mapping) and "name" in spec:
            options = {k: v for k, v in spec.items() if k != "name"}
            name = spec["name"]
        else:
            raise ConfigError(key, f"expected a step name or {{name: ..., ...}}, got {spec!r}")
        if name not in STEPS:
            raise ConfigError(key, f"unknown prefilter step {name!r}; known: {', '.join(sorted(STEPS))}")
        out.append((key, name, options))
    return out


def check_steps(steps: Sequence[Any] | None, repeats: int, ts: float) -> None:
    """Refuse, before any experiment runs, the steps its data cannot take: an unknown step,
    ``average_repeats`` of one run, a ``lowpass`` cutoff at or above the Nyquist frequency (on a
    live device the experiment is not run for nothing)."""
    for key, name, options in _parsed(steps):
        try:  # (the steps' own checks, on what is known before the data)
            if name == "average_repeats" and repeats <= 1:
                raise ConfigError("", NOT_REPEATED)
            if name == "lowpass" and isinstance(options.get("cutoff_hz"), (int, float)):
                _nyquist(options["cutoff_hz"], ts)
        except ConfigError as err:
            raise err.within(key) from None


def prefilter(exp: Experiment, steps: Sequence[Any] | None) -> Experiment:
    """Apply the named steps in order."""
    for key, name, options in _parsed(steps):
        try:
            exp = STEPS[name](exp, **options)
        except ConfigError as err:
            raise err.within(key) from None
        except TypeError as err:
            raise ConfigError(key, f"bad options for {name}: {err}") from None
    return exp

"""``acquire.dry_run=true``: the planned experiment in words, computed from the config alone.

Nothing is sent to the plant (a device is not even connected): the lines say how long each stage
keeps the plant busy, what the reference (or the open-loop input) spans, and the limits that will
hold, so that a user can check a session on a rig before starting it.
"""

from __future__ import annotations

import numpy as np

from methods.base import OnlineMethod
from methods.core.errors import ConfigError
from pipeline.config import RunConfig
from plants.mimo import MIMOPlant

__all__ = ["plan_lines"]


def _span(seconds: float, samples: int, ts: float, runs: int) -> str:
    runs_text = f", {runs} runs" if runs > 1 else ", 1 run"
    return f"{seconds:g} s on the plant ({samples:,} samples at {ts:g} s){runs_text}"


def plan_lines(run: RunConfig) -> list[str]:
    """The plan of a run on a plant (not recorded data), one line per item."""
    comps, settings = run.components, run.settings
    plant, source = comps.plant, comps.source
    if plant is None or source is None:
        raise ConfigError("acquire.dry_run", "a dry run plans an experiment on a plant; plant=recorded runs none")
    if isinstance(plant, MIMOPlant):
        raise ConfigError("acquire.dry_run", "a dry run of a multivariable plant is not planned yet")
    ts = plant.sample_time
    _, sig = source.sampled(ts)
    acq, val = settings.acquire, settings.validate
    n_warm = int(round(acq.warmup_s / ts))
    per_run = sig.size + n_warm
    lines = ["dry run: nothing was sent to the plant",
             f"plant {plant.where}: sample time {ts:g} s"]
    what = "reference" if acq.loop == "closed" else "input"
    how = (f"closed loop with the initial controller {acq.initial_params}" if acq.loop == "closed"
           else "open loop: u is the data signal")
    online = isinstance(comps.method, OnlineMethod)
    runs = 1 if online else acq.repeats
    lines.append(f"{'tune online' if online else 'acquire'}: {how}; {what} {np.min(sig):g} .. {np.max(sig):g}"
                 f"{f' after {acq.warmup_s:g} s of warm-up at {sig[0]:g}' if n_warm else ''}; "
                 f"{_span(per_run * runs * ts, per_run * runs, ts, runs)}")
    total = per_run * runs
    if not online:
        n_val = per_run * val.repeats
        lines.append(f"validate: the tuned controller, {_span(n_val * ts, n_val, ts, val.repeats)}")
        total += n_val
    lines.append(f"in all: at least {total * ts:g} s on the plant")
    lines.append("limits: " + ", ".join(plant.limits_text()))
    return lines

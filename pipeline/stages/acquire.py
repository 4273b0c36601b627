"""The acquire stage: run the initial experiment on a simulated plant, or read a recorded one."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from methods.core import checks
from methods.core.analysis import require_stabilising
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
from methods.core.seeds import Streams
from pipeline.config.schema import AcquireSettings
from pipeline.data.recorded import RecordedData
from pipeline.data.sources import Signal
from pipeline.stages.loop import LoopData, open_loop, run_loop
from plants.base import Plant

log = logging.getLogger(__name__)


def read_recorded(recording: RecordedData, base_dir: Path | None, instrument: bool) -> Experiment:
    """The recorded experiment (relative paths from the launch folder)."""
    exp = recording.load(base_dir)
    if instrument and exp.y_iv is None:
        raise ConfigError(str(exp.meta["source"]), "method.instrument needs a y_iv column in the data file")
    return exp


def acquire(plant: Plant, source: Signal, controller: LinearController | None, theta0: np.ndarray | None,
            settings: AcquireSettings, streams: Streams, instrument: bool = False) -> Experiment:
    """Run the initial experiment on a simulated plant.

    Parameters
    ----------
    plant : Plant
    source : Signal
        Reference (closed loop) or input (open loop).
    controller, theta0 : LinearController, ndarray
        The initial controller of a closed-loop experiment.
    settings : AcquireSettings
        ``acquire.*``: loop, warm-up, repeats (and the key of the initial gains, named in errors).
    streams : Streams
        The noise seed of each run (``acquisition(i)``) and of the instrument experiment.
    instrument : bool
        Also run a second experiment with the same input and independent noise (``y_iv``).
    """
    if source is None:
        raise ConfigError("data", "a simulated plant needs a data source (data=step|sinusoid|square|prbs|...)")
    ts = plant.sample_time
    t, sig = source.sampled(ts)
    n_warm = int(round(settings.warmup_s / ts))
    checks.samples(n_warm, "acquire.warmup_s", f"{settings.warmup_s:g} s is {n_warm:,} samples of {ts:g} s")
    checks.samples(sig.size * settings.repeats, "acquire.repeats", f"{settings.repeats} runs of {sig.size:,} samples "
                                                                   f"are {sig.size * settings.repeats:,} samples")
    c0 = None
    if settings.loop == "open":
        plant.require_open_loop_stable("acquire.loop")
        run = lambda i: open_loop(plant, sig, streams.acquisition(i))
    else:
        if controller is None or theta0 is None:
            first = controller.names[0] if controller else "KP"
            raise ConfigError("acquire.initial_params", "a closed-loop experiment needs the initial controller's "
                                                        "gains, and the controller group gives none "
                                                        "(controller.initial_params is null): give them, e.g. "
                                                        f"acquire.initial_params={{{first}: ...}}, "
                                                        "or use acquire.loop=open")
        c0 = controller.tf(theta0)
        g = plant.linear_model()
        if g is not None:
            require_stabilising(g, c0, settings.initial_params_key)
        run = lambda i: run_loop(plant, c0, sig, streams.acquisition(i), n_warm)
    data = run(0)
    if c0 is not None and not (np.all(np.isfinite(data.y)) and np.max(np.abs(data.y)) < 1e12):
        raise ConfigError(settings.initial_params_key, "the initial controller does not stabilise the plant "
                                               "(the initial experiment diverged)")
    if not (np.all(np.isfinite(data.y)) and np.all(np.isfinite(data.u))):
        raise ConfigError("data", "the experiment's signals overflowed (not finite): check data.amplitude, "
                                  "data.offset and data.filter")
    u_runs = y_runs = None
    y_true = data.y_true if c0 is not None else None
    if settings.repeats > 1:
        runs: list[LoopData] = [data] + [run(i) for i in range(1, settings.repeats)]
        u_runs, y_runs = np.array([d.u for d in runs]), np.array([d.y for d in runs])
        if y_true is not None:
            y_true = np.mean([d.y_true for d in runs], axis=0)
    y_iv = None
    if instrument:
        if not plant.is_open_loop_stable():
            raise ConfigError("method.instrument", f"plant {plant.name} is unstable in open loop: "
                                                   "the instrument experiment cannot replay u")
        y_iv = open_loop(plant, data.u, streams.instrument()).y
    meta = {"plant": plant.name, "loop": settings.loop, "source": "data", "signal": source.name, "recorded": False,
            "repeats": settings.repeats, "warmup_s": settings.warmup_s, "is_step": bool(source.is_step),
            "step_start": source.step_time(t, sig), "step_amplitude": float(source.amplitude),
            "offset": float(source.offset)}
    log.info("acquired %d samples (%s loop, %s) from plant %s", t.size, settings.loop, source.name, plant.name)
    return Experiment(ts=ts, t=t, r=data.r, u=data.u, y=data.y, y_iv=y_iv, meta=meta, u_runs=u_runs, y_runs=y_runs,
                      y_true=y_true)

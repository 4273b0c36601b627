"""The acquire stage: run the initial experiment, or read a recorded one."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from methods.controllers import LinearController
from methods.errors import ConfigError
from pipeline.experiment import Experiment
from pipeline.loop import closed_loop, closed_loop_poles, open_loop
from pipeline.signals import Signal
from plants.base import Plant
from plants.recorded import RecordedPlant

log = logging.getLogger(__name__)

#: Offset between the noise seed of the initial experiment and that of the instrument experiment.
IV_SEED_OFFSET = 7919


def acquire(plant: Plant, source: Signal | None, controller: LinearController | None, theta0: np.ndarray | None,
            loop: str = "closed", seed: int | None = None, instrument: bool = False,
            base_dir: Path | None = None, theta0_key: str = "acquire.initial_params", warmup_s: float = 0.0,
            repeats: int = 1) -> Experiment:
    """Run (or read) the initial experiment.

    Parameters
    ----------
    plant : Plant
        The simulated plant, or a :class:`~plants.recorded.RecordedPlant`.
    source : Signal
        Reference (closed loop) or input (open loop).
    controller, theta0 : LinearController, ndarray
        The initial controller of a closed-loop experiment.
    loop : {"closed", "open"}
        ``acquire.loop``.
    seed : int, optional
        Noise seed of the experiment (default: the plant's own).
    instrument : bool
        Also run a second experiment with the same input and independent noise (``y_iv``).
    theta0_key : str
        Config key of ``theta0``, named in errors.
    warmup_s : float
        Run the loop this long at the reference's initial value first and record only what follows
        (an operating point reached before the experiment, as on a real machine).
    repeats : int
        Run the experiment this many times with independent noise (seeds seed, seed + 1, ...); the
        runs are kept for time-synchronous averaging.
    """
    if isinstance(plant, RecordedPlant):
        exp = plant.load(base_dir)
        if instrument and exp.y_iv is None:
            raise ConfigError(str(exp.meta["source"]), "method.instrument needs a y_iv column in the data file")
        return exp
    if loop not in ("closed", "open"):
        raise ConfigError("acquire.loop", f"expected closed or open, got {loop!r}")
    if source is None:
        raise ConfigError("data", "a simulated plant needs a data source (data=step|sinusoid|square|prbs|...)")
    ts = plant.sample_time
    t, sig = source.generate(ts)
    if not isinstance(repeats, int) or repeats < 1:
        raise ConfigError("acquire.repeats", f"must be a whole number >= 1, got {repeats!r}")
    if not warmup_s >= 0:
        raise ConfigError("acquire.warmup_s", f"must be non-negative, got {warmup_s!r}")
    n_warm = int(round(warmup_s / ts))
    if loop == "open":
        if not plant.is_open_loop_stable():
            raise ConfigError("acquire.loop", f"plant {plant.name} is unstable in open loop; "
                                              "use acquire.loop=closed with a stabilising initial controller")
        data = open_loop(plant, sig, seed)
        c0 = None
    else:
        if controller is None or theta0 is None:
            raise ConfigError(theta0_key, "a closed-loop experiment needs the initial controller's gains "
                                          "(or acquire.loop=open)")
        c0 = controller.tf(theta0)
        g = plant.linear_model()
        if g is not None:
            poles = closed_loop_poles(g, c0)
            radius = float(np.max(np.abs(poles))) if poles.size else 0.0
            if radius >= 1.0 + 1e-9:
                raise ConfigError(theta0_key, "the initial controller does not stabilise the plant "
                                              f"(closed-loop pole radius {radius:.4f})")
        data = run_loop(plant, c0, sig, seed, n_warm)
        if not (np.all(np.isfinite(data.y)) and np.max(np.abs(data.y)) < 1e12):
            raise ConfigError(theta0_key, "the initial controller does not stabilise the plant "
                                          "(the initial experiment diverged)")
    u_runs = y_runs = None
    y_true = data.y_true if loop == "closed" else None
    if repeats > 1:
        base = seed if seed is not None else getattr(plant, "seed", 0) or 0
        runs = [data] + [run_loop(plant, c0, sig, base + i, n_warm) if c0 is not None else open_loop(plant, sig, base + i)
                         for i in range(1, repeats)]
        u_runs, y_runs = np.array([d.u for d in runs]), np.array([d.y for d in runs])
        if y_true is not None:
            y_true = np.mean([d.y_true for d in runs], axis=0)
    y_iv = None
    if instrument:
        if not plant.is_open_loop_stable():
            raise ConfigError("method.instrument", f"plant {plant.name} is unstable in open loop: "
                                                   "the instrument experiment cannot replay u")
        iv_seed = (seed if seed is not None else getattr(plant, "seed", 0) or 0) + IV_SEED_OFFSET
        y_iv = open_loop(plant, data.u, iv_seed).y
    meta = {"plant": plant.name, "loop": loop, "source": "data", "signal": source.name, "recorded": False,
            "repeats": repeats, "warmup_s": float(warmup_s),
            "is_step": bool(source.is_step), "step_start": float(source.start), "step_amplitude": float(source.amplitude),
            "offset": float(source.offset)}
    log.info("acquired %d samples (%s loop, %s) from plant %s", t.size, loop, source.name, plant.name)
    return Experiment(ts=ts, t=t, r=data.r, u=data.u, y=data.y, y_iv=y_iv, meta=meta, u_runs=u_runs, y_runs=y_runs,
                      y_true=y_true)


def run_loop(plant: Plant, controller, r: np.ndarray, seed, n_warm: int = 0, compensator=None):
    """The closed loop on ``r``, after ``n_warm`` samples at r(0) that are run but not returned."""
    from pipeline.loop import LoopData

    if n_warm <= 0:
        return closed_loop(plant, controller, r, seed, compensator=compensator)
    full = np.concatenate([np.full(n_warm, r[0]), r])
    d = closed_loop(plant, controller, full, seed, compensator=compensator)
    return LoopData(r=d.r[n_warm:], u=d.u[n_warm:], y=d.y[n_warm:],
                    y_true=None if d.y_true is None else d.y_true[n_warm:])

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
            base_dir: Path | None = None, theta0_key: str = "acquire.initial_params") -> Experiment:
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
    if loop == "open":
        if not plant.is_open_loop_stable():
            raise ConfigError("acquire.loop", f"plant {plant.name} is unstable in open loop; "
                                              "use acquire.loop=closed with a stabilising initial controller")
        data = open_loop(plant, sig, seed)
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
        data = closed_loop(plant, c0, sig, seed)
        if not (np.all(np.isfinite(data.y)) and np.max(np.abs(data.y)) < 1e12):
            raise ConfigError(theta0_key, "the initial controller does not stabilise the plant "
                                          "(the initial experiment diverged)")
    y_iv = None
    if instrument:
        if not plant.is_open_loop_stable():
            raise ConfigError("method.instrument", f"plant {plant.name} is unstable in open loop: "
                                                   "the instrument experiment cannot replay u")
        iv_seed = (seed if seed is not None else getattr(plant, "seed", 0) or 0) + IV_SEED_OFFSET
        y_iv = open_loop(plant, data.u, iv_seed).y
    meta = {"plant": plant.name, "loop": loop, "source": "data", "signal": source.name, "recorded": False,
            "is_step": bool(source.is_step), "step_start": float(source.start), "step_amplitude": float(source.amplitude),
            "offset": float(source.offset)}
    log.info("acquired %d samples (%s loop, %s) from plant %s", t.size, loop, source.name, plant.name)
    return Experiment(ts=ts, t=t, r=data.r, u=data.u, y=data.y, y_iv=y_iv, meta=meta)

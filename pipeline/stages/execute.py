"""The stages of one run in order: acquire → prefilter → tune → validate (online methods: acquire and
tune are one simulation), on the typed configuration :func:`pipeline.config.read` gives.

The sequence tells the two kinds of method apart by type (:class:`~methods.base.OfflineMethod`,
:class:`~methods.base.OnlineMethod`) and knows no method by name.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from methods.base import OnlineMethod, Progress
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError
from methods.core.mimo import MIMOController
from pipeline.config import RunConfig
from pipeline.config.compose import make_controller
from pipeline.data.recorded import RecordedData
from pipeline.stages.acquire import acquire, read_recorded
from pipeline.stages.mimo import execute_mimo, execute_mimo_recorded
from pipeline.stages.prefilter import check_steps, prefilter
from pipeline.stages.state import JobState
from pipeline.stages.tune import tune_offline, tune_online
from pipeline.stages.validate import validate, validate_recorded
from plants.mimo import MIMOPlant

__all__ = ["execute", "recorded_theta"]

log = logging.getLogger("pipeline")


def execute(run: RunConfig, launch_dir: Path, job: JobState, progress: Progress | None = None,
            out_dir: Path | None = None) -> None:
    """Run the stages, filling ``job``. Raises on any bad input. A plant that keeps a session log
    (a live device) writes it to ``out_dir/device.csv`` as it runs, and is closed at the end
    (the safe input, then disconnected) whatever happens."""
    plant = run.components.plant
    if plant is None or isinstance(plant, MIMOPlant):
        _stages(run, launch_dir, job, progress)
        return
    job.ts = plant.sample_time
    if out_dir is not None:
        plant.record_to(out_dir / "device.csv")
    try:
        _stages(run, launch_dir, job, progress)
    finally:
        plant.close()
        if job.validation is not None:
            job.validation.metrics.update(plant.run_metrics())


def _stages(run: RunConfig, launch_dir: Path, job: JobState, progress: Progress | None) -> None:
    t_start = time.perf_counter()
    comps, settings = run.components, run.settings
    acq = settings.acquire
    job.notes.extend(comps.notes)
    method, plant = comps.method, comps.plant
    job.method_name = method.name
    if isinstance(plant, MIMOPlant):
        job.mimo = execute_mimo(plant, comps.source, comps.controller_factory, method, comps.solver, settings,
                                comps.streams)
        job.notes.extend(job.mimo.notes)
        job.timings["total_time_s"] = time.perf_counter() - t_start
        return
    if plant is not None:
        job.input_range, job.shaded = plant.input_range, plant.shaded()
        job.units = (plant.output_unit, plant.input_unit)
        job.dead_zone, job.linear = plant.has_dead_zone, plant.is_linear
        job.controller = make_controller(comps.controller_factory, plant.sample_time)
        if isinstance(job.controller, MIMOController):
            raise ConfigError("controller", f"a multivariable controller, and plant {plant.name} has one loop: use "
                                            "controller=pi or pid (the _diagonal and _full ones are for "
                                            "plant=wood_berry, quadruple_tank or tf_mimo)")
        job.theta0 = None if acq.initial_params is None else \
            job.controller.check_theta(acq.initial_params, key=acq.initial_params_key)

    t0 = time.perf_counter()
    if isinstance(method, OnlineMethod):
        assert plant is not None and comps.source is not None and job.controller is not None  # (compose refuses else)
        if job.theta0 is None:
            raise ConfigError("acquire.initial_params", "online tuning needs initial gains")
        job.raw, job.result = tune_online(method, plant, comps.source, job.controller, job.theta0, comps.streams)
        job.data = job.raw
        log.info("online: %.0f s simulated in %.3f s (%.0fx real time); final gains %s", job.raw.n * job.raw.ts,
                 job.result.tune_time_s, job.result.metrics["realtime_factor"],
                 {k: float(f"{v:.6g}") for k, v in job.result.params.items()})
    else:
        assert comps.solver is not None
        if plant is not None:
            check_steps(comps.prefilter, acq.repeats, plant.sample_time)  # (before the experiment, not after it)
            job.raw = acquire(plant, comps.source, job.controller, job.theta0, acq, comps.streams,
                              instrument=method.requires_instrument)
        else:
            assert comps.recording is not None
            if comps.recording.channels(launch_dir) > 1:
                job.mimo = execute_mimo_recorded(comps.recording, launch_dir, comps.controller_factory, method,
                                                 comps.solver, settings)
                job.notes.extend(job.mimo.notes)
                job.timings["total_time_s"] = time.perf_counter() - t_start
                return
            job.raw = read_recorded(comps.recording, launch_dir, instrument=method.requires_instrument)
            job.controller = make_controller(comps.controller_factory, job.raw.ts)
            job.theta0, notes = recorded_theta(comps.recording, run, job.controller, launch_dir)
            job.notes.extend(notes)
        job.timings["acquire_time_s"] = time.perf_counter() - t0
        log.info("acquire: %d samples at ts=%g s in %.3f s", job.raw.n, job.raw.ts, job.timings["acquire_time_s"])
        job.data = prefilter(job.raw, comps.prefilter)
        job.result = tune_offline(method, comps.solver, job.data, job.controller, job.theta0, progress,
                                  acq.initial_params_key)
        log.info("tune: %s in %.3f s, cost %.6g, params %s", method.name, job.result.tune_time_s, job.result.cost,
                 {k: float(f"{v:.6g}") for k, v in job.result.params.items()})

    t0 = time.perf_counter()
    m = method.reference_tf(job.raw.ts)
    val = settings.validate
    if plant is None:
        job.validation = validate_recorded(job.raw, job.data, job.result, method, m, val.predictor,
                                           comps.streams.prediction(), job.theta0)
    else:
        job.validation = validate(plant, job.raw, job.data, job.result, m, comps.streams,
                                  reference=validation_reference(run, job.raw.ts, job.raw.n), warmup_s=acq.warmup_s,
                                  repeats=val.repeats, method=method, predictor=val.predictor, theta0=job.theta0)
    job.timings["validate_time_s"] = time.perf_counter() - t0
    job.timings["total_time_s"] = time.perf_counter() - t_start
    job.validation.metrics.update(job.timings)


def recorded_theta(recording: RecordedData, run: RunConfig, controller: LinearController,
                   launch_dir: Path) -> tuple[np.ndarray | None, list[str]]:
    """θ0 of recorded data: the controller that took it (``plant.initial_params``, ``acquire.initial_params``
    or the file's sidecar), or unknown (the controller group's default gains are not taken for it)."""
    gains, key = recording.initial_gains(launch_dir)
    acq = run.settings.acquire
    if recording.initial_params is None and acq.initial_params is not None and acq.initial_params_key == \
            "acquire.initial_params":
        gains, key = acq.initial_params, "acquire.initial_params"
    if gains is None:
        return None, ["the controller that took the recorded data is unknown (state it as plant.initial_params "
                      "or in the file's sidecar .json): initial_params is null"]
    return controller.check_theta(gains, key=key), []


def validation_reference(run: RunConfig, ts: float, n: int) -> np.ndarray | None:
    """The reference of ``validate.reference`` at the experiment's sampling time, or None: the experiment's own."""
    source = run.components.validation_source
    if source is None:
        return None
    reference = source.sampled(ts, "validate.reference")[1]
    if reference.size != n:
        raise ConfigError("validate.reference.duration", "must give as many samples as the initial experiment")
    return reference

"""One run end to end: compose → acquire → prefilter → tune → validate → record.

:func:`run_job` is the body of the Hydra task function. Any error becomes one line naming the config
key or file at fault, ``summary.json`` with ``status: failed``, and an MLflow run marked FAILED.
The pipeline tells the two kinds of method apart by type (:class:`~methods.base.OfflineMethod`,
:class:`~methods.base.OnlineMethod`) and knows no method by name.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from methods.base import OnlineMethod, Progress, TuningResult
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
import pipeline.resolvers  # noqa: F401,E402 - the ddtune.* resolvers, registered in every worker that runs a job
from pipeline import ui
from pipeline.validate import Validation

log = logging.getLogger("pipeline")


@dataclass
class JobState:
    """What the stages have produced so far (a failed run records what it has)."""

    raw: Experiment | None = None
    data: Experiment | None = None
    controller: LinearController | None = None
    theta0: np.ndarray | None = None
    result: TuningResult | None = None
    validation: Validation | None = None
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    input_range: tuple[float, float] | None = None
    method_name: str = ""
    units: tuple[str, str] = ("", "")
    shaded: list[tuple[float, float, str]] = field(default_factory=list)


def execute(cfg: DictConfig, launch_dir: Path, job: JobState, progress: Progress | None = None) -> None:
    """Run the stages, filling ``job``. Raises on any bad input."""
    from pipeline.acquire import AcquireSettings, acquire, read_recorded
    from pipeline.compose import build, initial_params_key, initial_theta, make_controller
    from pipeline.prefilter import prefilter
    from pipeline.tune import tune_offline, tune_online
    from pipeline.validate import validate, validate_recorded

    from pipeline.verdict import fail_on

    t_start = time.perf_counter()
    fail_on(cfg)  # (checked before any work)
    comps = build(cfg, launch_dir)
    job.notes.extend(comps.notes)
    choices = _choices()
    if choices:
        log.info("composed: %s", ", ".join(f"{k}={v}" for k, v in choices.items() if v is not None))
    method, plant = comps.method, comps.plant
    job.method_name = method.name
    if plant is not None:
        job.input_range, job.units, job.shaded = plant.input_range, (plant.output_unit, plant.input_unit), plant.shaded()
    settings = AcquireSettings.from_config(cfg.get("acquire") or {}, initial_params_key(cfg))
    val_repeats = validate_repeats(cfg)
    predictor = predictor_choice(cfg)

    t0 = time.perf_counter()
    if plant is not None:
        job.controller = make_controller(comps.controller_factory, plant.sample_time)
        job.theta0 = initial_theta(cfg, job.controller)
    if isinstance(method, OnlineMethod):
        if job.theta0 is None:
            raise ConfigError("acquire.initial_params", "online tuning needs initial gains")
        job.raw, job.result = tune_online(method, plant, comps.source, job.controller, job.theta0, comps.streams)
        job.data = job.raw
        log.info("online: %.0f s simulated in %.3f s (%.0fx real time); final gains %s", job.raw.n * job.raw.ts,
                 job.result.tune_time_s, job.result.metrics["realtime_factor"],
                 {k: float(f"{v:.6g}") for k, v in job.result.params.items()})
    else:
        if plant is not None:
            job.raw = acquire(plant, comps.source, job.controller, job.theta0, settings, comps.streams,
                              instrument=method.requires_instrument)
        else:
            job.raw = read_recorded(comps.recording, launch_dir, instrument=method.requires_instrument)
            job.controller = make_controller(comps.controller_factory, job.raw.ts)
            job.theta0, job.notes = recorded_theta(cfg, comps.recording, job.controller, launch_dir)
        job.timings["acquire_time_s"] = time.perf_counter() - t0
        log.info("acquire: %d samples at ts=%g s in %.3f s", job.raw.n, job.raw.ts, job.timings["acquire_time_s"])
        job.data = prefilter(job.raw, comps.prefilter)
        job.result = tune_offline(method, comps.solver, job.data, job.controller, job.theta0, progress,
                                  settings.theta0_key)
        log.info("tune: %s in %.3f s, cost %.6g, params %s", method.name, job.result.tune_time_s, job.result.cost,
                 {k: float(f"{v:.6g}") for k, v in job.result.params.items()})

    t0 = time.perf_counter()
    m = method.reference_tf(job.raw.ts)
    if plant is None:
        job.validation = validate_recorded(job.raw, job.data, job.result, method, m, predictor,
                                           comps.streams.prediction(), job.theta0)
    else:
        job.validation = validate(plant, job.raw, job.data, job.result, m, comps.streams,
                                  reference=validation_reference(cfg, job.raw), warmup_s=settings.warmup_s,
                                  repeats=val_repeats, method=method, predictor=predictor, theta0=job.theta0)
    job.timings["validate_time_s"] = time.perf_counter() - t0
    job.timings["total_time_s"] = time.perf_counter() - t_start
    job.validation.metrics.update(job.timings)


def predictor_choice(cfg: DictConfig) -> str:
    """``validate.predictor``, checked."""
    from methods.predict import PREDICTORS

    value = (cfg.get("validate") or {}).get("predictor", "auto")
    if value is None:
        return "none"
    if value not in PREDICTORS:
        raise ConfigError("validate.predictor", f"unknown predictor {value!r}; choose one of {', '.join(PREDICTORS)}")
    return str(value)


def _choices() -> dict[str, Any]:
    """The group choices of the running job (what the plant, the method and the command line chose)."""
    from hydra.core.hydra_config import HydraConfig

    try:
        return {k: v for k, v in HydraConfig.get().runtime.choices.items() if not k.startswith("hydra")}
    except ValueError:  # (no Hydra config: a call from a script)
        return {}


def recorded_theta(cfg: DictConfig, recording, controller: LinearController,
                   launch_dir: Path) -> tuple[np.ndarray | None, list[str]]:
    """θ0 of recorded data: the controller that took it (``plant.initial_params``, ``acquire.initial_params``
    or the file's sidecar), or unknown (the controller group's default gains are not taken for it)."""
    gains, key = recording.initial_gains(launch_dir)
    if recording.initial_params is None and cfg.acquire.get("initial_params") is not None:
        gains = OmegaConf.to_container(cfg.acquire.initial_params, resolve=True)
        key = "acquire.initial_params"
    if gains is None:
        return None, ["the controller that took the recorded data is unknown (state it as plant.initial_params "
                      "or in the file's sidecar .json): initial_params is null"]
    return controller.check_theta(gains, key=key), []


def validate_repeats(cfg: DictConfig) -> int:
    """``validate.repeats``: a whole number ≥ 1."""
    repeats = (cfg.get("validate") or {}).get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ConfigError("validate.repeats", f"must be a whole number >= 1, got {repeats!r}")
    return repeats


def validation_reference(cfg: DictConfig, raw: Experiment) -> np.ndarray | None:
    """The reference of ``validate.reference`` (a data-source config), or None: the experiment's own."""
    from pipeline.compose import instantiate_group

    vcfg = cfg.get("validate") or {}
    if vcfg.get("reference") is None:
        return None
    try:
        reference = instantiate_group(vcfg, "reference").generate(raw.ts)[1]
    except ConfigError as err:
        raise err.within("validate.reference") from None
    if reference.size != raw.n:
        raise ConfigError("validate.reference.duration", "must give as many samples as the initial experiment")
    return reference


def run_job(cfg: DictConfig) -> dict[str, Any]:
    """The Hydra task: execute, record ``summary.json``, log to MLflow; fail loudly on bad input.

    Whatever happens the job ends with its ``summary.json`` (status ok, failed or killed) and, when
    it is tracked, an MLflow run in the same state: bad input is one ``error:`` line and exit 1;
    SIGINT/SIGTERM mark the run KILLED and stop (exit 130); a tracking store or server that cannot
    be used leaves the job untracked with one warning line (``tracking.required=true``: exit 1).
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from pipeline import record
    from pipeline.compose import initial_params_spec, one_line
    from pipeline.console import job_line, run_summary, ui_link
    from pipeline.schema import check_settings
    from pipeline.tracking import SIZE_ENV
    from pipeline.verdict import fail_on, judge

    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    launch_dir = Path(hc.runtime.cwd)
    multirun = hc.mode == RunMode.MULTIRUN
    choices = {k: v for k, v in hc.runtime.choices.items() if not k.startswith("hydra")}
    raw_seed = cfg.get("seed", 0)
    seed = raw_seed if isinstance(raw_seed, int) and not isinstance(raw_seed, bool) else None

    tracker, untracked = open_job_tracker(cfg, hc, choices, seed, out_dir, launch_dir, multirun)

    def progress(step: int, best: float) -> None:
        if tracker is not None:
            tracker.step_metric("best_cost", best, step)

    job = JobState()
    error: str | None = None
    status = "ok"
    try:
        with terminate_as_interrupt():
            check_settings(OmegaConf.to_container(cfg, resolve=True))
            execute(cfg, launch_dir, job, progress=progress)
    except KeyboardInterrupt:
        status, error = "killed", "interrupted (SIGINT or SIGTERM) before the run finished"
        log.error("run %s", error)
    except Exception as err:  # noqa: BLE001 - every failure is recorded, then reported
        status, error = "failed", one_line(err)
        log.error("run failed: %s", error)
        log.debug("%s", traceback.format_exc())

    result, val = job.result, job.validation
    if job.controller is not None and job.theta0 is not None:
        initial = job.controller.named(job.theta0)
    elif job.raw is not None and job.raw.meta.get("recorded"):
        initial = None  # the controller that took the data is unknown
    else:
        try:
            initial = initial_params_spec(cfg)
        except Exception:  # noqa: BLE001 - (a bad initial_params is the error already)
            initial = None
    verdict = None
    if not error:
        verdict = judge(val.metrics, result, val.loop, job.raw, job.input_range, job.theta0, job.method_name)
        if verdict.bad:
            log.warning("verdict %s: %s", verdict.verdict, "; ".join(verdict.reasons))
    notes = job.notes + (val.notes if val is not None else []) + ([f"not tracked: {untracked}"] if untracked else [])
    doc = record.summary(status, error, choices, seed if seed is not None else 0,
                         params=result.params if result is not None and not error else None,
                         initial_params=initial, metrics=val.metrics if val is not None and not error else None,
                         mlflow_run_id=tracker.run_id if tracker else None, notes=notes,
                         verdict=None if verdict is None else verdict.verdict,
                         reasons=[] if verdict is None else list(verdict.reasons))
    try:
        minimal = cfg.get("artifacts", "all") == "minimal"
        files = record.write_outputs(out_dir, job, doc, error, figures=bool(cfg.get("plots", True) is not False)
                                     and not minimal, minimal=minimal)
    except OSError as err:  # a full or read-only disk: the run fails, in one line, and MLflow says so
        status, error = "failed", f"could not write the results to {out_dir}: {err.strerror or err}"
        doc = {**doc, "status": status, "error": error}
        files = []
        log.error("run failed: %s", error)

    if tracker is not None:
        try:
            record.log_run(tracker, doc, job, [*files, out_dir / ".hydra", out_dir / f"{hc.job.name}.log"],
                           out_dir, error)
        except Exception as err:  # noqa: BLE001
            untracked = one_line(err)
            log.warning("MLflow logging failed (%s); the results are in %s", untracked, out_dir)
    required = _required(cfg)
    if untracked:
        print(f"{'error' if required else 'warning'}: not tracked: {untracked} (the results are in {out_dir})",
              file=sys.stderr, flush=True)
    if status == "killed":
        print(f"error: {error}", file=sys.stderr)
        raise KeyboardInterrupt
    failing = fail_on(cfg) if not error else set()
    if multirun:
        total = os.environ.get(SIZE_ENV)
        print(job_line(doc, job_label(hc), int(hc.job.num), int(total) if total else None), flush=True)
        return doc
    if error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(1)
    print(run_summary(doc, out_dir, ui_link(tracker.uri, tracker.experiment_id, tracker.run_id) if tracker else ""),
          flush=True)
    if verdict is not None and verdict.verdict in failing:
        print(f"error: verdict {verdict.verdict} is in fail_on: {'; '.join(verdict.reasons)}", file=sys.stderr)
        raise SystemExit(1)
    if untracked and required:
        raise SystemExit(1)
    return doc


def _required(cfg: DictConfig) -> bool:
    value = (cfg.get("tracking") or {}).get("required", False)
    return value is True


def open_job_tracker(cfg: DictConfig, hc: Any, choices: dict, seed: int | None, out_dir: Path, launch_dir: Path,
                     multirun: bool) -> tuple[Any, str | None]:
    """The job's MLflow run, its params logged at once (a killed job's run has them): (tracker or
    None, why it is not tracked or None). Tracking never loses the job's result."""
    from pipeline.compose import one_line
    from pipeline.schema import Tracking
    from pipeline.tracking import PARENT_ENV, Tracker, prepare, process_tags

    try:
        tracking = OmegaConf.to_container(cfg.get("tracking") or {}, resolve=True)
        settings = Tracking.check(tracking)
    except Exception:  # noqa: BLE001 - a bad tracking key fails the run (check_settings); it is recorded
        # as FAILED where the valid keys (or the defaults) put the store
        tracking = {k: v for k, v in (OmegaConf.to_container(cfg.get("tracking") or {}, resolve=False) or {}).items()
                    if k in ("uri", "root", "experiment") and isinstance(v, str) and v.strip() and "${" not in v
                    and not (k == "root" and Path(v).is_file())}
        settings = Tracking.check(tracking)
    if not settings.enabled:
        return None, None
    try:
        uri, exp_id = prepare(tracking, launch_dir)
        swept = ui.swept_values(hc) if multirun else None
        run_name = ui.run_name(choices, swept, seed)
        tags = {f"choice.{k}": v for k, v in choices.items() if v is not None}
        tags["job.output_dir"] = str(out_dir)
        tags["job.overrides"] = json.dumps([str(o) for o in OmegaConf.to_container(hc.overrides.task, resolve=False)])
        tags.update(process_tags())
        tags.update(ui.provenance_tags(hc.runtime.choices.get("hydra/launcher")))
        if multirun:
            tags["sweep.dir"] = str(Path(hc.sweep.dir).resolve())
        tracker = Tracker(uri, exp_id, run_name, tags, parent_run_id=os.environ.get(PARENT_ENV) if multirun else None)
        tracker.experiment_id = exp_id
    except Exception as err:  # noqa: BLE001 - tracking must never lose the result
        log.warning("MLflow tracking unavailable (%s): results are in %s only", one_line(err), out_dir)
        return None, one_line(err)
    try:
        tracker.log_params(ui.job_params(cfg, choices))
    except Exception as err:  # noqa: BLE001
        log.warning("MLflow params not logged: %s", one_line(err))
    return tracker, None


@contextmanager
def terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt (as SIGINT does) while the stages run, so that a killed job
    records itself as killed; the previous handler comes back afterwards."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def job_label(hc: Any) -> str:
    """The swept choices of a sweep's job (from the launching process), e.g. ``case=case3,method=mvrft_d``."""
    from pipeline.tracking import KEYS_ENV

    keys = [k for k in os.environ.get(KEYS_ENV, "").split(",") if k]
    overrides = [str(o) for o in OmegaConf.to_container(hc.overrides.task, resolve=False)]
    chosen = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") in keys] if keys else overrides
    return ",".join(chosen)

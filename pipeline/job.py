"""The orchestrator: one job end to end, the body of the Hydra task function.

Hydra's config is read once (:mod:`pipeline.config`): the job's context, its typed settings and
components; the stages run on those (:mod:`pipeline.stages`), the results are written
(:mod:`pipeline.record`) and tracked (:mod:`pipeline.tracking`). Nothing below this module sees a
``DictConfig``.

Whatever happens the job ends with its ``summary.json`` (status ok, failed or killed) and, when it
is tracked, an MLflow run in the same state: bad input is one ``error:`` line naming the key or
file at fault and exit 1; SIGINT/SIGTERM mark the run KILLED and stop (exit 130); a tracking store
or server that cannot be used leaves the job untracked with one warning line
(``tracking.required=true``: exit 1).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import sys
import threading
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from omegaconf import DictConfig, OmegaConf

from methods.core.errors import one_line
from pipeline import config
from pipeline.config.context import JobContext, config_values, job_context, raw_values
from pipeline.config.environment import LAUNCHER_ENV, sweep_size
from pipeline.config.schema import Settings, TrackingSettings
from pipeline.record import artifacts, names
from pipeline.record import mimo as mimo_files
from pipeline.record.console import job_line, run_summary
from pipeline.record.links import ui_link
from pipeline.stages.execute import execute
from pipeline.stages.state import JobState
from pipeline.stages.verdict import Verdict, judge, judge_mimo
from pipeline.tracking.job import log_job, open_tracker
from pipeline.tracking.tracker import Tracker

__all__ = ["run_job"]

log = logging.getLogger("pipeline")


def run_job(cfg: DictConfig) -> dict[str, Any]:
    """The Hydra task: read the config, run the stages, record ``summary.json``, log to MLflow;
    fail loudly on bad input (see the module doc)."""
    ctx = job_context()
    if OmegaConf.select(cfg, "acquire.dry_run") is True:
        return _dry_run(cfg, ctx)
    first = config.early(cfg)
    tracker, untracked = open_tracker(ctx, first.tracking, first.seed, lambda: names.short_params(
        ctx.choices, config_values(cfg), names.changed_keys(raw_values(cfg), ctx.typed_keys)))

    def progress(step: int, best: float) -> None:
        if tracker is not None:
            tracker.step_metric("best_cost", best, step)

    job = JobState()
    settings: Settings | None = None
    status, error = "ok", None
    try:
        with terminate_as_interrupt():
            run = config.read(cfg, ctx.launch_dir)
            settings = run.settings
            log.info("composed: %s", ", ".join(f"{k}={v}" for k, v in ctx.choices.items() if v is not None))
            execute(run, ctx.launch_dir, job, progress=progress, out_dir=ctx.out_dir)
    except KeyboardInterrupt as err:
        status, error = "killed", "interrupted (SIGINT or SIGTERM) before the run finished"
        job.partial = getattr(err, "partial", None)
        log.error("run %s", error)
    except Exception as err:  # noqa: BLE001 - every failure is recorded, then reported
        status, error = "failed", one_line(err)
        job.partial = getattr(err, "partial", None)
        log.error("run failed: %s", error)
        log.debug("%s", traceback.format_exc())

    with signals_deferred():  # (a second SIGTERM, e.g. a worker pool's shutdown, waits for the records)
        doc, verdict, untracked = _record(ctx, job, status, error, first, untracked, tracker, settings)
    return _report(ctx, doc, verdict, doc["status"], doc["error"], untracked, tracker, first.tracking,
                   settings.failing if settings is not None and not doc["error"] else frozenset())


def _dry_run(cfg: DictConfig, ctx: JobContext) -> dict[str, Any]:
    """``acquire.dry_run=true``: the plan printed and in ``summary.json`` (status ``dry_run``); no
    plant touched, no MLflow run."""
    from pipeline.stages.plan import plan_lines

    try:
        lines = plan_lines(config.read(cfg, ctx.launch_dir))
    except Exception as err:  # noqa: BLE001 - bad input: one line and exit 1, as a run's
        print(f"error: {one_line(err)}", file=sys.stderr)
        raise SystemExit(1) from None
    doc = artifacts.summary("dry_run", None, ctx.choices, int(OmegaConf.select(cfg, "seed") or 0), notes=lines)
    ctx.out_dir.mkdir(parents=True, exist_ok=True)
    artifacts.write_json(ctx.out_dir / artifacts.SUMMARY, doc)
    print("\n".join(lines), flush=True)
    return doc


def _record(ctx: JobContext, job: JobState, status: str, error: str | None, first: config.Early, untracked: str | None,
            tracker: Tracker | None, settings: Settings | None) -> tuple[dict[str, Any], Verdict, str | None]:
    """summary.json, the run folder's files and the MLflow run: (summary, verdict, why untracked)."""
    doc, verdict = _summary(ctx, job, status, error, first, untracked, tracker)
    try:
        figures = settings.figures if settings else True
        minimal = settings is not None and settings.artifacts == "minimal"
        if job.mimo is None:
            files = artifacts.write_outputs(ctx.out_dir, job, doc, error, figures=figures, minimal=minimal)
        else:
            files = mimo_files.write_outputs(ctx.out_dir, job.mimo, doc, error, figures=figures, minimal=minimal)
    except OSError as err:  # a full or read-only disk: the run fails, in one line, and MLflow says so
        status, error = "failed", f"could not write the results to {ctx.out_dir}: {err.strerror or err}"
        doc = {**doc, "status": status, "error": error}
        files = [f for f in (ctx.out_dir / artifacts.SUMMARY,) if f.exists()]
        with contextlib.suppress(OSError):  # (the summary already written says ok: it is corrected if it can be)
            artifacts.write_json(ctx.out_dir / artifacts.SUMMARY, doc)
        log.error("run failed: %s", error)
    if tracker is not None:
        try:
            log_job(tracker, doc, job, [*files, ctx.out_dir / ".hydra", ctx.out_dir / f"{ctx.job_name}.log"],
                    ctx.out_dir, error)
        except Exception as err:  # noqa: BLE001 - the results are safe in the run folder
            untracked = one_line(err)
            log.warning("MLflow logging failed (%s); the results are in %s", untracked, ctx.out_dir)
    return doc, verdict, untracked


def _summary(ctx: JobContext, job: JobState, status: str, error: str | None, first: config.Early,
             untracked: str | None, tracker: Tracker | None) -> tuple[dict[str, Any], Verdict | None]:
    """The ``summary.json`` document and the verdict (None for a run that did not complete)."""
    if job.mimo is not None and not error:
        return _mimo_summary(ctx, job, status, first, tracker, untracked)
    result, val = job.result, job.validation
    open_loop = job.raw is not None and job.raw.meta.get("loop") == "open" and not job.raw.meta.get("online")
    if open_loop:
        initial = None  # no controller took the data: there is no initial loop
    elif job.controller is not None and job.theta0 is not None:
        initial = job.controller.named(job.theta0)
    elif job.raw is not None and job.raw.meta.get("recorded"):
        initial = None  # the controller that took the data is unknown
    else:
        initial = first.initial_params
    verdict = None
    if not error:
        verdict = judge(val.metrics, result, val.loop, job.raw, job.input_range, job.theta0, job.method_name,
                        dead_zone=job.dead_zone, linear=job.linear, expected=val.y_model)
        if verdict.bad:
            log.warning("verdict %s: %s", verdict.verdict, "; ".join(verdict.reasons))
    notes = job.notes + (val.notes if val is not None else []) + ([f"not tracked: {untracked}"] if untracked else [])
    doc = artifacts.summary(status, error, ctx.choices, first.seed if first.seed is not None else 0,
                            params=result.params if result is not None and not error else None,
                            initial_params=initial, metrics=val.metrics if val is not None and not error else None,
                            mlflow_run_id=tracker.run_id if tracker else None, notes=notes,
                            verdict=None if verdict is None else verdict.verdict,
                            reasons=[] if verdict is None else list(verdict.reasons))
    return doc, verdict


def _mimo_summary(ctx: JobContext, job: JobState, status: str, first: config.Early, tracker: Tracker | None,
                  untracked: str | None) -> tuple[dict[str, Any], Verdict]:
    """The ``summary.json`` document and the verdict of a multivariable plant's run."""
    run = job.mimo
    assert run is not None
    verdict = judge_mimo(run.metrics, validated=run.validation is not None)
    if verdict.bad:
        log.warning("verdict %s: %s", verdict.verdict, "; ".join(verdict.reasons))
    initial = None if run.theta0 is None else run.controller.named(run.theta0)
    notes = job.notes + ([f"not tracked: {untracked}"] if untracked else [])
    doc = artifacts.summary(status, None, ctx.choices, first.seed if first.seed is not None else 0,
                            params=run.params, initial_params=initial, metrics=run.metrics,
                            mlflow_run_id=tracker.run_id if tracker else None, notes=notes, verdict=verdict.verdict,
                            reasons=list(verdict.reasons))
    return doc, verdict


def _report(ctx: JobContext, doc: dict[str, Any], verdict: Verdict | None, status: str, error: str | None,
            untracked: str | None, tracker: Tracker | None, tracking: TrackingSettings,
            failing: frozenset[str]) -> dict[str, Any]:
    """The job's last lines and its exit: a sweep's job prints one line and returns; a single run
    prints its summary, or its error and exits 1 (also for a verdict in ``fail_on``)."""
    required = tracking.required
    if untracked:
        print(f"{'error' if required else 'warning'}: not tracked: {untracked} (the results are in {ctx.out_dir})",
              file=sys.stderr, flush=True)
    if status == "killed":
        print(f"error: {error}", file=sys.stderr)
        raise KeyboardInterrupt
    if ctx.multirun:
        print(job_line(doc, ctx.out_dir.name, sweep_size()), flush=True)
        return doc
    if error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(1)
    link = ui_link(tracker.uri, tracker.experiment_id, tracker.run_id, tracking.ui_url) if tracker else ""
    print(run_summary(doc, ctx.out_dir, link), flush=True)
    if verdict is not None and verdict.verdict in failing:
        print(f"error: verdict {verdict.verdict} is in fail_on: {'; '.join(verdict.reasons)}", file=sys.stderr)
        raise SystemExit(1)
    if untracked and required:
        raise SystemExit(1)
    return doc


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt (as SIGINT does) while the stages run, so that a killed job
    records itself as killed; the previous handler comes back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    stop = threading.Event()
    launcher = _launcher_pid()
    if launcher is not None:
        threading.Thread(target=_watch_launcher, args=(launcher, stop), name="ddtune-watch", daemon=True).start()
    try:
        yield
    finally:
        stop.set()
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGTERM and SIGINT wait while the run's results are written and logged: a signal that
    arrives then (a worker pool shutting down after the launcher was killed) is delivered after
    them, so that a stopped run's summary and MLflow status are complete, never half-written."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: caught.append(signum))
                for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            os.kill(os.getpid(), caught[0])


def _launcher_pid() -> int | None:
    """The sweep's launching process when this job runs in a worker of it on this host (else None)."""
    host, _, pid = os.environ.get(LAUNCHER_ENV, "").rpartition(":")
    if not pid.isdigit() or host != socket.gethostname() or int(pid) == os.getpid():
        return None
    return int(pid)


def _watch_launcher(pid: int, stop: threading.Event, every: float = 0.5) -> None:
    """SIGTERM to this job (recorded as killed) once the launching process is gone: after ``kill -9``
    of the launcher its workers would run their jobs on for minutes, their runs RUNNING."""
    while not stop.wait(every):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            log.error("the sweep's launching process (pid %d) is gone: this job stops", pid)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        except PermissionError:  # (alive, another user's: not ours, but alive)
            continue

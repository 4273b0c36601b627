"""Hydra callback of the pipeline: the MLflow store before jobs start, a sweep's parent run, the
sweep's closing table (printed, and saved as ``summary.md`` / ``summary.csv`` in the sweep folder;
see :mod:`pipeline.tracking.sweep`), and a non-zero exit when any job of a sweep failed or ended
with a verdict in ``fail_on`` (each listed in one line).

Hydra hands the callback its config; :func:`pipeline.config.context.launch_spec` reads it once.
"""

from __future__ import annotations

import logging
import os
import shlex
import shutil
import socket
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from methods.core.errors import one_line
from pipeline.config.context import LaunchSpec, launch_spec, pin_sweep_dir
from pipeline.config.environment import (
    DOWN_ENV,
    KEYS_ENV,
    LAUNCHER_ENV,
    PARENT_ENV,
    SIZE_ENV,
    URI_ENV,
    sweep_keys,
    sweep_size,
)
from pipeline.record import names
from pipeline.record.links import run_url, runs_url, serve_port
from pipeline.tracking.store import client, prepare, process_tags
from pipeline.tracking.sweep import (
    JobOutcome,
    Outcome,
    figure,
    outcome,
    ranked,
    sweep_failures,
    sweep_jobs,
    sweep_table,
    write_outcome,
)

log = logging.getLogger(__name__)

#: Launchers whose jobs may run on other machines.
CLUSTER_LAUNCHERS = ("ray_cluster", "slurm", "submitit_slurm")


def check_output_dir(folder: Path, key: str) -> None:
    """The run or sweep folder can be created and written, else one ``error:`` line and exit 1
    (before Hydra would fail on it with a traceback)."""
    probe = folder
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        print(f"error: {key}: {probe.resolve()} is a file, so {folder} cannot be created", file=sys.stderr, flush=True)
        raise SystemExit(1)
    if not os.access(probe, os.W_OK | os.X_OK):
        print(f"error: {key}: {folder} cannot be created: {probe} is not writable", file=sys.stderr, flush=True)
        raise SystemExit(1)


def check_launcher(config: Any) -> None:
    """The launcher's own settings that would fail with a traceback or hang (joblib's
    ``n_jobs: 0``; Ray's ``num_cpus: 0``, which starts no job; SLURM without ``sbatch``): one
    ``error:`` line and exit 1, before the sweep's parent run exists."""
    from omegaconf import OmegaConf

    checks = (("hydra.launcher.n_jobs", lambda v: isinstance(v, int) and not isinstance(v, bool) and v != 0,
               "a whole number other than 0 (-1: every core)"),
              ("hydra.launcher.ray.init.num_cpus", lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
               "a whole number >= 1"))
    for key, ok, what in checks:
        value = OmegaConf.select(config, key, default=None, throw_on_missing=False)
        if value is not None and not ok(value):
            print(f"error: {key}: must be {what}, got {value!r}", file=sys.stderr, flush=True)
            raise SystemExit(1)
    target = str(OmegaConf.select(config, "hydra.launcher._target_", default="") or "")
    if target.endswith("SlurmLauncher") and shutil.which("sbatch") is None:
        print("error: hydra/launcher=slurm: sbatch is not on this machine's PATH (no SLURM cluster here): launch "
              "from a login node of the cluster, or sweep here with hydra/launcher=joblib (or submitit_local)",
              file=sys.stderr, flush=True)
        raise SystemExit(1)


def _size(axes: dict[str, list[str]]) -> int:
    size = 1
    for values in axes.values():
        size *= len(values)
    return size


class PipelineCallback(Callback):
    """Prepare tracking in the launching process and report a sweep's outcome."""

    def __init__(self) -> None:
        self._parent: str | None = None
        self._uri: str | None = None
        self._axes: dict[str, list[str]] = {}
        self._exp: str | None = None
        self._command = ""

    def _setup(self, spec: LaunchSpec) -> tuple[str, str]:
        """The store (created once, under a lock) or the server (checked once, with a short timeout)
        in the launching process. A server that does not answer: the jobs run untracked without
        trying again (``DOWN_ENV``), or, with ``tracking.required=true``, nothing runs (exit 1)."""
        if spec.tracking is None or not spec.tracking.enabled:
            return "", ""
        try:
            uri, exp_id = prepare(spec.tracking, os.getcwd())
        except Exception as err:  # noqa: BLE001 - any store or server fault: one line
            reason = " ".join(str(err).split()) or type(err).__name__
            if spec.tracking.required:
                print(f"error: tracking.required: {reason}", file=sys.stderr, flush=True)
                raise SystemExit(1) from None
            print(f"warning: not tracked: {reason}; the jobs run untracked (results in summary.json)",
                  file=sys.stderr, flush=True)
            os.environ[DOWN_ENV] = reason
            return "", ""
        # Jobs, in this process or in workers started after this point, log to exactly this store.
        os.environ[URI_ENV] = uri
        return uri, exp_id

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        spec = launch_spec(config)
        check_output_dir(spec.run_dir, "hydra.run.dir")
        self._setup(spec)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        spec = launch_spec(config, sweep=True)
        if spec.axes is not None:
            os.environ[SIZE_ENV] = str(_size(spec.axes))
            os.environ[KEYS_ENV] = ",".join(spec.axes)
        check_output_dir(spec.sweep_dir, "hydra.sweep.dir")
        check_launcher(config)
        os.environ[LAUNCHER_ENV] = f"{socket.gethostname()}:{os.getpid()}"  # (workers stop when it is gone)
        pin_sweep_dir(config)
        uri, exp_id = self._setup(spec)
        if not uri:
            return
        if spec.launcher in CLUSTER_LAUNCHERS and uri.startswith("sqlite:"):
            print(f"warning: hydra/launcher={spec.launcher}: the jobs log to the embedded store {uri}, which only "
                  "this machine's jobs can reach; for jobs on other machines start `ddtune-server` and export "
                  "MLFLOW_TRACKING_URI", file=sys.stderr, flush=True)
        try:
            self._open_parent(spec, uri, exp_id)
        except Exception as err:  # noqa: BLE001 - the jobs are still logged, without a parent
            log.warning("MLflow parent run could not be created (%s); jobs are logged without a parent", one_line(err))

    def _open_parent(self, spec: LaunchSpec, uri: str, exp_id: str) -> None:
        from mlflow.entities import Param

        axes = spec.axes or {}
        size = _size(axes)
        self._command = "python -m pipeline -m " + " ".join(spec.overrides)
        store = client(uri)
        run = store.create_run(exp_id, run_name=names.sweep_name(axes, size, spec.preset),
                               tags={"sweep.overrides": " ".join(spec.overrides)[:5000],
                                     "sweep.dir": str(spec.sweep_dir.resolve()),
                                     "mlflow.note.content": f"`{self._command}` (running)",
                                     **names.provenance_tags(spec.launcher), **process_tags()})
        self._parent, self._uri, self._axes, self._exp = run.info.run_id, uri, axes, exp_id
        params = {f"sweep.{k}": ",".join(v) for k, v in axes.items()}
        params.update({o.split("=", 1)[0].lstrip("+~"): o.split("=", 1)[1] for o in spec.overrides
                       if "=" in o and o.split("=", 1)[0].lstrip("+~") not in axes})
        params["jobs"] = str(size)
        store.log_batch(run.info.run_id, params=[Param(k[:250], v[:6000]) for k, v in params.items()])
        os.environ[PARENT_ENV] = self._parent
        log.info("MLflow parent run %s for the sweep", self._parent)

    def _results(self, result: Outcome, ui_url: str | None) -> list[str]:
        """One line per group winner and one for the best job, each with the link to its run where
        it was tracked."""
        metric = result.metric
        if metric is None:
            return []

        def link(job: JobOutcome) -> str:
            run = (job.doc or {}).get("mlflow_run_id")
            return f" {run_url(self._uri, self._exp, run, ui_url)}" if run and self._uri and self._exp else ""

        lines = []
        for w in result.winners:
            mean = f"mean of {w.jobs} jobs" if w.jobs > 1 else "1 job"
            if len(w.scores) > 1:
                ranking = ", ".join(f"{m} {v:.4g}" for m, v in w.scores.items())
                head = f"winner of {w.group}: {w.label} ({metric}, {mean} each: {ranking})"
            else:
                against = f", initially {w.initial:.4g}" if w.initial is not None else ""
                head = f"{w.group}: {w.label} {metric} {w.value:.4g} ({mean}{against})"
            lines.append(f"{head}, best job {w.job.name}{link(w.job)}")
        best = result.best
        if best is not None and len(lines) != 1:
            lines.append(f"best {metric} {figure(best, metric):.4g}: job {best.name}{link(best)}")
        return lines

    def _close_parent(self, jobs: list[JobOutcome], failures: list[tuple[str, str]], table: str, sweep_dir: Path,
                      expected: int | None, metric: str | None, results: list[str]) -> None:
        assert self._uri is not None and self._parent is not None
        store = client(self._uri)
        values = [((j.doc or {}).get("method") or "", v) for j in jobs
                  if metric and ranked(j) and (v := figure(j, metric)) is not None]
        store.set_tag(self._parent, "sweep.failed_jobs", str(len(failures)))
        if metric:
            store.set_tag(self._parent, "sweep.ranked_on", metric)
        store.set_tag(self._parent, "mlflow.note.content",
                      names.parent_description(self._command, self._axes, expected or len(jobs), failures, table,
                                               results))
        for key, value in (names.sweep_metrics(values, metric) if metric else {}).items():
            store.log_metric(self._parent, key, value)
        for name in ("summary.csv", "summary.md", "sweep.json", "sweep.png"):
            if (sweep_dir / name).exists():
                store.log_artifact(self._parent, str(sweep_dir / name))
        store.set_terminated(self._parent, status="FAILED" if failures else "FINISHED")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        spec = launch_spec(config)
        sweep_dir = spec.sweep_dir
        ui_url = spec.tracking.ui_url if spec.tracking else None
        expected = sweep_size()
        jobs = sweep_jobs(sweep_dir, self._uri, self._parent, expected)
        table = ""
        try:
            table = sweep_table(jobs, sweep_keys(), sweep_dir)
            if table:
                print(table, flush=True)
        except Exception as err:  # noqa: BLE001 - the table is a convenience; the summaries are safe
            log.warning("no sweep table: %s", one_line(err))
        failures = sweep_failures(jobs, spec.failing, expected)
        axes = self._axes or spec.axes or {}
        result = outcome(jobs, axes)
        metric, results = result.metric, self._results(result, ui_url)
        for line in results:
            print(line, flush=True)
        try:
            write_outcome(sweep_dir, jobs, axes, result, draw=config.get("plots", True) is True)
        except Exception as err:  # noqa: BLE001 - a convenience beside the table; the summaries are safe
            log.warning("no sweep.json / sweep.png: %s", one_line(err))
        print(f"{len(jobs)} job(s): " + ", ".join(f"{n} {v}" for v, n in result.verdicts.items())
              + (f"; the table in {sweep_dir / 'summary.md'} and summary.csv" if table else f"; in {sweep_dir}"),
              flush=True)
        if self._parent and self._uri:
            try:
                self._close_parent(jobs, failures, table, sweep_dir, expected, metric, results)
            except Exception as err:  # noqa: BLE001 - the jobs' own runs are closed already
                log.warning("MLflow parent run could not be closed (%s)", one_line(err))
            serve = "" if self._uri.startswith("http") else \
                f"  (after: mlflow ui --backend-store-uri {shlex.quote(self._uri)}{serve_port(ui_url)})"
            jobs_only = f"tags.mlflow.parentRunId = '{self._parent}'"
            print(f"MLflow sweep: {runs_url(self._uri, self._exp, jobs_only, ui_url, metric)}{serve}", flush=True)
            os.environ.pop(PARENT_ENV, None)
        for key in (SIZE_ENV, KEYS_ENV, DOWN_ENV):
            os.environ.pop(key, None)
        if failures:
            for job_dir, error in failures:
                print(f"error: {job_dir}: {error}", file=sys.stderr)
            print(f"error: {len(failures)} job(s) of the sweep failed", file=sys.stderr)
            raise SystemExit(1)

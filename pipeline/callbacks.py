"""Hydra callback of the pipeline: the MLflow store before jobs start, a sweep's parent run, the
sweep's closing table (printed, and saved as ``summary.md`` / ``summary.csv`` in the sweep folder;
see :mod:`pipeline.sweep`), and a non-zero exit when any job of a sweep failed or ended with a
verdict in ``fail_on`` (each listed in one line)."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from pipeline import ui
from pipeline.sweep import sweep_axes, sweep_failures, sweep_jobs, sweep_size, sweep_table
from pipeline.tracking import DOWN_ENV, KEYS_ENV, PARENT_ENV, SIZE_ENV, URI_ENV, _client, prepare, process_tags

log = logging.getLogger(__name__)


def check_output_dir(path: str, key: str) -> None:
    """The run or sweep folder can be created and written, else one ``error:`` line and exit 1
    (before Hydra would fail on it with a traceback)."""
    folder = Path(path)
    probe = folder
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        print(f"error: {key}: {probe.resolve()} is a file, so {folder} cannot be created", file=sys.stderr, flush=True)
        raise SystemExit(1)
    if not os.access(probe, os.W_OK | os.X_OK):
        print(f"error: {key}: {folder} cannot be created: {probe} is not writable", file=sys.stderr, flush=True)
        raise SystemExit(1)


#: Launchers whose jobs may run on other machines.
CLUSTER_LAUNCHERS = ("ray_cluster", "slurm", "submitit_slurm")


def _parent_summary(jobs, failures, table: str, axes, size: int, command: str):
    """The parent run's description, metrics and table artifact from the sweep's jobs."""
    rows = [{"method": (j.doc or {}).get("method"), "status": (j.doc or {}).get("status"),
             "J": ((j.doc or {}).get("metrics") or {}).get("J")} for j in jobs]
    return ui.parent_description(command, axes, size, failures, table), ui.sweep_metrics(rows)


def pin_sweep_dir(config: DictConfig) -> None:
    """Make the sweep folder absolute (as resolved here, its timestamp included) for every job:
    workers of a Ray cluster run in their own folder and would put a relative one there."""
    from omegaconf import open_dict, read_write

    folder = Path(str(config.hydra.sweep.dir)).resolve()
    quoted = "'" + str(folder).replace("\\", "\\\\").replace("'", "\\'") + "'"
    with read_write(config.hydra.overrides), open_dict(config.hydra.overrides):
        config.hydra.overrides.hydra.append(f"hydra.sweep.dir={quoted}")


class PipelineCallback(Callback):
    """Prepare tracking in the launching process and report a sweep's outcome."""

    def __init__(self) -> None:
        self._parent: str | None = None
        self._uri: str | None = None
        self._axes: dict[str, list[str]] = {}
        self._exp: str | None = None
        self._command = ""

    def _setup(self, config: DictConfig) -> tuple[str, str]:
        """The store (created once, under a lock) or the server (checked once, with a short timeout)
        in the launching process. A server that does not answer: the jobs run untracked without
        trying again (``DOWN_ENV``), or, with ``tracking.required=true``, nothing runs (exit 1)."""
        try:
            tracking = OmegaConf.to_container(config.get("tracking") or {}, resolve=True) or {}
        except Exception:  # noqa: BLE001 - a bad tracking key fails each job, in one line
            return "", ""
        if tracking.get("enabled", True) is False:
            return "", ""
        try:
            uri, exp_id = prepare(tracking, os.getcwd())
        except Exception as err:  # noqa: BLE001
            reason = " ".join(str(err).split()) or type(err).__name__
            if tracking.get("required") is True:
                print(f"error: tracking.required: {reason}", file=sys.stderr, flush=True)
                raise SystemExit(1)
            print(f"warning: not tracked: {reason}; the jobs run untracked (results in summary.json)",
                  file=sys.stderr, flush=True)
            os.environ[DOWN_ENV] = reason
            return "", ""
        # Jobs, in this process or in workers started after this point, log to exactly this store.
        os.environ[URI_ENV] = uri
        return uri, exp_id

    def _close_parent(self, jobs, failures, table: str, sweep_dir: Path, expected: int | None) -> None:
        client = _client(self._uri)
        note, metrics = _parent_summary(jobs, failures, table, self._axes, expected or len(jobs), self._command)
        client.set_tag(self._parent, "sweep.failed_jobs", str(len(failures)))
        client.set_tag(self._parent, "mlflow.note.content", note)
        for key, value in metrics.items():
            client.log_metric(self._parent, key, value)
        for name in ("summary.csv", "summary.md"):
            if (sweep_dir / name).exists():
                client.log_artifact(self._parent, str(sweep_dir / name))
        client.set_terminated(self._parent, status="FAILED" if failures else "FINISHED")

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        check_output_dir(str(config.hydra.run.dir), "hydra.run.dir")
        self._setup(config)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        axes: dict[str, list[str]] = {}
        try:
            axes = sweep_axes(config)
            os.environ[SIZE_ENV] = str(sweep_size(axes))
            os.environ[KEYS_ENV] = ",".join(axes)
        except Exception as err:  # noqa: BLE001 - progress lines are a convenience
            log.debug("sweep axes unknown: %s", err)
        check_output_dir(str(config.hydra.sweep.dir), "hydra.sweep.dir")
        pin_sweep_dir(config)
        uri, exp_id = self._setup(config)
        if not uri:
            return
        launcher = config.hydra.runtime.choices.get("hydra/launcher")
        if launcher in CLUSTER_LAUNCHERS and uri.startswith("sqlite:"):
            print(f"warning: hydra/launcher={launcher}: the jobs log to the embedded store {uri}, which only this "
                  f"machine's jobs can reach; for jobs on other machines start `python -m pipeline.server` and "
                  f"export MLFLOW_TRACKING_URI", file=sys.stderr, flush=True)
        try:
            # the overrides as typed: interpolations in them (${hydra:job.num}) belong to the jobs
            overrides = [str(o) for o in OmegaConf.to_container(config.hydra.overrides.task, resolve=False)]
            choices = config.hydra.runtime.choices
            self._command = "python -m pipeline -m " + " ".join(overrides)
            client = _client(uri)
            run = client.create_run(exp_id, run_name=ui.sweep_name(axes, sweep_size(axes), choices.get("experiment")),
                                    tags={"sweep.overrides": " ".join(overrides)[:5000],
                                          "sweep.dir": str(Path(str(config.hydra.sweep.dir)).resolve()),
                                          "mlflow.note.content": f"`{self._command}` (running)",
                                          **ui.provenance_tags(choices.get("hydra/launcher")), **process_tags()})
            self._parent, self._uri, self._axes, self._exp = run.info.run_id, uri, axes, exp_id
            from mlflow.entities import Param

            params = {f"sweep.{k}": ",".join(v) for k, v in axes.items()}
            params.update({o.split("=", 1)[0].lstrip("+~"): o.split("=", 1)[1] for o in overrides
                           if "=" in o and o.split("=", 1)[0].lstrip("+~") not in axes})
            params["jobs"] = str(sweep_size(axes))
            client.log_batch(run.info.run_id, params=[Param(k[:250], v[:6000]) for k, v in params.items()])
            os.environ[PARENT_ENV] = self._parent
            log.info("MLflow parent run %s for the sweep", self._parent)
        except Exception as err:  # noqa: BLE001
            log.warning("MLflow parent run could not be created (%s); jobs are logged without a parent", err)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from pipeline.verdict import fail_on

        sweep_dir = Path(str(config.hydra.sweep.dir))
        size = os.environ.get(SIZE_ENV)
        expected = int(size) if size and size.isdigit() else None
        jobs = sweep_jobs(sweep_dir, self._uri, self._parent, expected)
        table = ""
        try:
            table = sweep_table(jobs, [k for k in os.environ.get(KEYS_ENV, "").split(",") if k], sweep_dir)
            if table:
                print(table, flush=True)
        except Exception as err:  # noqa: BLE001 - the table is a convenience; the summaries are safe
            log.warning("no sweep table: %s", err)
        try:
            failing = fail_on(OmegaConf.to_container(config, resolve=False))
        except Exception:  # noqa: BLE001 - a bad fail_on fails each job already
            failing = set()
        failures = sweep_failures(jobs, failing, expected)
        if self._parent:
            try:
                self._close_parent(jobs, failures, table, sweep_dir, expected)
            except Exception as err:  # noqa: BLE001
                log.warning("MLflow parent run could not be closed (%s)", err)
            print(f"MLflow sweep: {ui.runs_url(self._uri, self._exp)}" + (
                "" if self._uri.startswith("http") else f"  (after: mlflow ui --backend-store-uri {self._uri})"),
                flush=True)
            os.environ.pop(PARENT_ENV, None)
        for key in (SIZE_ENV, KEYS_ENV, DOWN_ENV):
            os.environ.pop(key, None)
        if failures:
            for job_dir, error in failures:
                print(f"error: {job_dir}: {error}", file=sys.stderr)
            print(f"error: {len(failures)} job(s) of the sweep failed", file=sys.stderr)
            raise SystemExit(1)

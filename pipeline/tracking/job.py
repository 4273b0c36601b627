"""A job's MLflow run: opened when the job starts (its name, tags and params at once, so a killed
job's run has them) and filled when it ends (metrics, step metrics, status, dataset, artifacts).

Tracking never loses a job's result: a store or server that cannot be used leaves the job
untracked with one reason, which the orchestrator reports.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from methods.core.errors import one_line
from pipeline.config.context import JobContext
from pipeline.config.environment import PARENT_ENV
from pipeline.config.schema import TrackingSettings
from pipeline.data.recorded import to_frame
from pipeline.record import names
from pipeline.stages.state import JobState
from pipeline.tracking.store import prepare, process_tags
from pipeline.tracking.tracker import Tracker

__all__ = ["log_job", "open_tracker"]

log = logging.getLogger("pipeline")


def open_tracker(ctx: JobContext, settings: TrackingSettings, seed: int | None,
                 params: Callable[[], Mapping[str, str]]) -> tuple[Tracker | None, str | None]:
    """The job's MLflow run with its ``params()``: (tracker, None), (None, why it is not tracked), or
    (None, None) with ``tracking.enabled=false``."""
    if not settings.enabled:
        return None, None
    try:
        uri, exp_id = prepare(settings, ctx.launch_dir)
        run_name = names.run_name(ctx.choices, ctx.swept() if ctx.multirun else None, seed)
        tags = {f"choice.{k}": v for k, v in ctx.choices.items() if v is not None}
        tags["job.output_dir"] = str(ctx.out_dir)
        tags["job.overrides"] = json.dumps(list(ctx.overrides))
        tags.update(process_tags())
        tags.update(names.provenance_tags(ctx.launcher))
        if ctx.multirun and ctx.sweep_dir is not None:
            tags["sweep.dir"] = str(ctx.sweep_dir)
        parent = os.environ.get(PARENT_ENV) if ctx.multirun else None
        tracker = Tracker(uri, exp_id, run_name, tags, parent_run_id=parent)
    except Exception as err:  # noqa: BLE001 - tracking must never lose the result
        log.warning("MLflow tracking unavailable (%s): results are in %s only", one_line(err), ctx.out_dir)
        return None, one_line(err)
    try:
        tracker.log_params(params())
    except Exception as err:  # noqa: BLE001 - a run without params is still the run
        log.warning("MLflow params not logged: %s", one_line(err))
    return tracker, None


def log_job(tracker: Tracker, doc: Mapping[str, Any], job: JobState, files: list[Path], out_dir: Path,
            error: str | None) -> None:
    """Metrics, step metrics, status, dataset and artifacts of one job in its MLflow run."""
    result = job.result
    criterion = names.criterion_name(result.criterion) if result is not None else None
    for key, values in (result.series if result is not None else {}).items():  # online methods: SSE, gains
        for i, v in enumerate(values):
            tracker.step_metric(key, v, i)
    tracker.log_final(names.comparable_metrics(doc["metrics"] or {}, doc["params"] or {}, criterion,
                                               result.cost if result is not None and not error else None),
                      {"status": doc["status"], **({"error": error} if error else {}),
                       **({"verdict": doc["verdict"]} if doc.get("verdict") else {}),
                       **({"criterion": result.criterion or criterion} if result is not None else {}),
                       "mlflow.note.content": names.job_description(doc)})
    experiment = next((p for p in files if p.name == "experiment.csv"), None)
    if experiment is not None and job.raw is not None:
        try:  # (the dataset is a convenience of the UI: without it the run is still whole)
            tracker.log_dataset(to_frame(job.raw), experiment, doc.get("data"))
        except Exception as err:  # noqa: BLE001 - any store error; the run's own records go on
            log.warning("the run's dataset was not logged (%s); its data is the artifact experiment.csv", one_line(err))
    try:
        tracker.log_artifacts(files, out_dir)
    finally:  # (the run's status is set whatever happened before it)
        tracker.finish(ok=error is None, status="KILLED" if doc["status"] == "killed" else None)

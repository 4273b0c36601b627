"""The MLflow run of one job: params, metrics (batched), step metrics, tags, the input dataset and
the artifacts, every call retried on SQLite lock contention and never allowed to lose the job's
result (which ``summary.json`` holds first)."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.data.files import store_once
from pipeline.tracking.store import client, local_path

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Tracker"]


class Tracker:
    """The MLflow run of one job. Every call is best-effort: a tracking failure is logged, never
    allowed to lose the job's result (which ``summary.json`` holds first)."""

    def __init__(self, uri: str, experiment_id: str, run_name: str, tags: Mapping[str, str],
                 parent_run_id: str | None = None):
        from mlflow.entities import RunTag

        self.uri = uri
        self.experiment_id = experiment_id
        self.client = client(uri)
        tags = dict(tags)
        tags["mlflow.runName"] = run_name
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        run = _retry(lambda: self.client.create_run(experiment_id, run_name=run_name,
                                                    tags={k: str(v) for k, v in tags.items()}))
        self.run_id: str = run.info.run_id
        self._artifact_uri: str = run.info.artifact_uri
        self._tag = RunTag
        self._pending_steps: list[tuple[str, float, int]] = []
        self._last_flush = time.perf_counter()

    # -- logging ------------------------------------------------------------------------------
    def log_params(self, params: Mapping[str, str]) -> None:
        from mlflow.entities import Param

        items = [Param(k[:250], str(v)) for k, v in params.items()]
        for chunk in _chunks(items, 100):
            _retry(lambda chunk=chunk: self.client.log_batch(self.run_id, params=chunk))

    def step_metric(self, key: str, value: float, step: int) -> None:
        """Queue a step metric (e.g. best cost per iteration); flushed every few seconds."""
        self._pending_steps.append((key, float(value), int(step)))
        if time.perf_counter() - self._last_flush > 5.0:
            self.flush()

    def flush(self) -> None:
        from mlflow.entities import Metric

        if not self._pending_steps:
            return
        now = int(time.time() * 1000)
        items = [Metric(k, v, now, s) for k, v, s in self._pending_steps]
        self._pending_steps = []
        self._last_flush = time.perf_counter()
        for chunk in _chunks(items, 1000):
            _retry(lambda chunk=chunk: self.client.log_batch(self.run_id, metrics=chunk))

    def log_dataset(self, frame: pd.DataFrame, csv: Path, name: str | None = None) -> None:
        """The experiment's data (``frame``, written to ``csv``) as the run's input dataset (name,
        digest and source), so the UI's Datasets column shows which runs were tuned on the same data."""
        import warnings

        import mlflow.data
        from mlflow.entities import DatasetInput, InputTag

        with warnings.catch_warnings():  # (MLflow's hints on integer columns and on the source's kind)
            warnings.simplefilter("ignore")
            dataset = mlflow.data.from_pandas(frame, source=str(csv.resolve()), name=f"{name or 'experiment'} data")
            schema = frame_schema(frame)
            if schema is not None:  # (the dataset's cached schema, set before MLflow infers it value by value)
                dataset.__dict__["schema"] = schema
            entity = dataset._to_mlflow_entity()
        # (jobs that share their data, a seed study's, log the same dataset at once: the one whose
        # insert loses the race finds the winner's row when it tries again)
        _retry(lambda: self.client.log_inputs(self.run_id, [DatasetInput(entity, [InputTag("mlflow.data.context",
                                                                                            "tuning")])]),
               also=("unique constraint failed: datasets",))

    def log_final(self, metrics: Mapping[str, float], tags: Mapping[str, Any]) -> None:
        """The job's metrics, its queued step metrics and its closing tags in one batch (one
        transaction of the store; more only beyond MLflow's 1000 entities per batch)."""
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, 0) for k, v in metrics.items() if v is not None]
        items += [Metric(k, v, now, step) for k, v, step in self._pending_steps]
        self._pending_steps = []
        labels = [self._tag(k, str(v)[:5000]) for k, v in tags.items()]
        room = 1000 - len(labels)
        _retry(lambda: self.client.log_batch(self.run_id, metrics=items[:room], tags=labels))
        for chunk in _chunks(items[room:], 1000):
            _retry(lambda chunk=chunk: self.client.log_batch(self.run_id, metrics=chunk))

    def log_artifacts(self, paths: Iterable[Path], folder: Path) -> None:
        """The run folder's files as the run's artifacts, stored once.

        With a local artifact store (the embedded one) each file is a hard link to the run folder's
        (one file with two names; a copy across file systems), never a symbolic link: MLflow refuses
        to serve a path that resolves outside its artifact folder, and deleting the run folder
        would empty the run. A tracking server gets an upload (the run folder keeps its files).
        """
        root = self._local_artifact_root()
        for p in paths:
            if not p.exists():
                continue
            rel = p.parent.relative_to(folder).as_posix() if p.parent != folder else None
            if root is not None:
                store_once(p, root / (rel or "") / p.name)
            elif p.is_dir():
                where = p.name if rel is None else f"{rel}/{p.name}"
                self.client.log_artifacts(self.run_id, str(p), artifact_path=where)
            else:
                self.client.log_artifact(self.run_id, str(p), artifact_path=rel)

    def _local_artifact_root(self) -> Path | None:
        """The run's artifact folder when the store is on this file system (None for a server)."""
        return local_path(self._artifact_uri)

    def finish(self, ok: bool, status: str | None = None) -> None:
        self.flush()
        _retry(lambda: self.client.set_terminated(self.run_id, status=status or ("FINISHED" if ok else "FAILED")))


def frame_schema(frame: pd.DataFrame) -> Any:
    """The schema MLflow infers for ``frame`` (``mlflow.types.Schema``), without testing each value in
    Python as its inference does for a column's missing values (13 ms for a 2000-sample record,
    seconds for a long one): the column types as MLflow infers them from the first row, whether a
    column misses a value as pandas tells. None for an empty frame (MLflow's inference then)."""
    from mlflow.types import ColSpec, Schema
    from mlflow.types.utils import _infer_schema

    if frame.empty:
        return None
    types = _infer_schema(frame.head(1))
    return Schema([ColSpec(c.type, c.name, required=not bool(frame[c.name].isna().any())) for c in types.inputs])


def _chunks(items: list, size: int) -> list[list]:
    """``items`` in lists of at most ``size`` (MLflow's batch limits: 100 params, 1000 metrics)."""
    return [items[i:i + size] for i in range(0, len(items), size)]


def _retry(fn, attempts: int = 5, wait: float = 0.2, also: tuple[str, ...] = ()):
    """Run ``fn``, retrying on SQLite lock contention between parallel jobs (and on the errors
    whose messages contain one of ``also``, lower case)."""
    for i in range(attempts):
        try:
            return fn()
        except Exception as err:
            text = str(err).lower()
            if i == attempts - 1 or not any(s in text for s in ("locked", *also)):
                raise
            time.sleep(wait * (2 ** i))


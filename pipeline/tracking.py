"""MLflow tracking: one run per Hydra job, a parent run per multirun sweep.

The store is embedded by default: ``sqlite:///<launch dir>/outputs/mlflow.db`` with artifacts under
``<launch dir>/outputs/mlartifacts``, both absolute, resolved once at launch. ``MLFLOW_TRACKING_URI``
(or ``tracking.uri``) points at a tracking server instead. The store and the experiment are created
by :class:`pipeline.callbacks.PipelineCallback` in the launching process, before any worker starts, because parallel jobs
that create a fresh SQLite store at once crash on schema creation. The parent run id of a sweep is
handed to the jobs in the environment variable :data:`PARENT_ENV`.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Mapping

try:  # (POSIX; elsewhere the store's creation is not serialised)
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None


log = logging.getLogger(__name__)

PARENT_ENV = "DDTUNE_MLFLOW_PARENT_RUN_ID"
#: The number of jobs of the sweep and its swept keys, for the jobs' progress lines.
SIZE_ENV = "DDTUNE_SWEEP_SIZE"
KEYS_ENV = "DDTUNE_SWEEP_KEYS"
URI_ENV = "MLFLOW_TRACKING_URI"
DEFAULT_EXPERIMENT = "ddtune"


def resolve_uri(tracking: Mapping[str, Any] | None, launch_dir: str | Path) -> tuple[str, str | None]:
    """Tracking URI and artifact root (None for a server, which has its own)."""
    tracking = tracking or {}
    env = os.environ.get(URI_ENV)
    if env:
        return env, None
    if tracking.get("uri"):
        return str(tracking["uri"]), None
    root = Path(tracking.get("root") or Path(launch_dir) / "outputs").resolve()
    return f"sqlite:///{root / 'mlflow.db'}", (root / "mlartifacts").as_uri()


def _client(uri: str):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


class TrackingError(RuntimeError):
    """The tracking store or server cannot be used (the run goes on untracked unless required)."""


#: MLflow's HTTP retry settings the pipeline sets unless the user did: a server that is down costs
#: seconds per call, not minutes (MLflow's defaults retry 7 times with a growing back-off).
HTTP_DEFAULTS = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "1", "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
                 "MLFLOW_HTTP_REQUEST_TIMEOUT": "5"}
#: Set by the launching process when the tracking server did not answer: jobs skip tracking at once.
DOWN_ENV = "DDTUNE_TRACKING_DOWN"
#: What a job reads from the environment the launching process prepared: launchers whose workers do
#: not inherit it (a Ray cluster) forward these (``${ddtune.forwarded_env:}``).
FORWARDED_ENV = (URI_ENV, PARENT_ENV, SIZE_ENV, KEYS_ENV, DOWN_ENV, *HTTP_DEFAULTS,
                 "MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD", "MLFLOW_TRACKING_TOKEN",
                 "MLFLOW_TRACKING_INSECURE_TLS", "MLFLOW_TRACKING_SERVER_CERT_PATH")


def _db_path(uri: str) -> Path | None:
    return Path(uri[len("sqlite:///"):]) if uri.startswith("sqlite:///") else None


@contextmanager
def store_lock(uri: str):
    """Serialise store creation and experiment set-up across processes: an exclusive lock on a
    file next to the SQLite store (two processes migrating a new store at once corrupt it)."""
    db = _db_path(uri)
    if db is None or fcntl is None:
        yield
        return
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def check_store(db: Path) -> None:
    """Repair or refuse a store left half-created by an interrupted schema migration (a leftover
    ``_alembic_tmp_*`` table): an empty one is removed and created again, one with runs refused."""
    import sqlite3

    if not db.exists():
        return
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        tables = {r[0] for r in con.execute("select name from sqlite_master where type='table'")}
        leftovers = sorted(t for t in tables if t.startswith("_alembic_tmp_"))
        if not leftovers:
            return
        runs = con.execute("select count(*) from runs").fetchone()[0] if "runs" in tables else 0
    if runs:
        raise TrackingError(f"the store {db} was left half-migrated (a leftover {leftovers[0]} table) and holds "
                            f"{runs} runs: back it up, then run `mlflow db upgrade sqlite:///{db}`")
    log.warning("the store %s was left half-created (a leftover %s table) and holds no runs: created again", db,
                leftovers[0])
    db.unlink()


def check_server(uri: str, timeout: float = 3.0) -> None:
    """One request to a tracking server's health endpoint, with a short timeout."""
    import urllib.request

    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout) as reply:
            if reply.status >= 400:
                raise TrackingError(f"the tracking server {uri} answers {reply.status}")
    except TrackingError:
        raise
    except Exception as err:  # noqa: BLE001 - refused, timed out, DNS, HTTP error
        raise TrackingError(f"the tracking server {uri} does not answer ({type(err).__name__}: "
                            f"{str(err).splitlines()[0] if str(err) else ''})") from None


def bound_http_retries() -> None:
    for key, value in HTTP_DEFAULTS.items():
        os.environ.setdefault(key, value)


def ensure_experiment(uri: str, name: str, artifact_root: str | None) -> str:
    """Create the store (if embedded) and the experiment once; return the experiment id. Runs of
    this host whose process is gone (killed) are closed as KILLED on the way."""
    if uri.startswith(("http://", "https://")):
        if os.environ.get(DOWN_ENV):
            raise TrackingError(os.environ[DOWN_ENV])
        bound_http_retries()
        check_server(uri)
    with store_lock(uri):
        db = _db_path(uri)
        if db is not None:
            check_store(db)
        client = _client(uri)
        exp = client.get_experiment_by_name(name)
        if exp is None:
            location = f"{artifact_root}/{name}" if artifact_root else None
            exp_id = client.create_experiment(name, artifact_location=location)
        else:
            exp_id = exp.experiment_id
        close_stale_runs(client, exp_id)
    return exp_id


def process_tags() -> dict[str, str]:
    """The tags that let a later launch tell a killed run from a running one."""
    return {"ddtune.pid": str(os.getpid()), "ddtune.host": socket.gethostname()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def search_all(client, experiment_ids: list[str], filter_string: str = "", page: int = 1000):
    """Every run that matches, page by page (a store of thousands of runs)."""
    token = None
    while True:
        runs = client.search_runs(experiment_ids, filter_string=filter_string, max_results=page, page_token=token)
        yield from runs
        token = runs.token
        if not token:
            return


def close_stale_runs(client, experiment_id: str) -> int:
    """Mark KILLED the RUNNING runs started on this host by a process that no longer exists."""
    host = socket.gethostname()
    try:
        runs = list(search_all(client, [experiment_id], "attributes.status = 'RUNNING'"))
    except Exception as err:  # noqa: BLE001 - a convenience; never blocks a launch
        log.debug("stale runs not checked: %s", err)
        return 0
    closed = 0
    for run in runs:
        tags = run.data.tags
        pid = tags.get("ddtune.pid")
        if tags.get("ddtune.host") != host or not pid or not pid.isdigit() or _alive(int(pid)):
            continue
        client.set_tag(run.info.run_id, "ddtune.closed", f"its process ({pid} on {host}) was gone at a later launch")
        client.set_terminated(run.info.run_id, status="KILLED")
        closed += 1
    if closed:
        log.warning("closed %d run(s) left RUNNING by a process that was killed (status KILLED)", closed)
    return closed


def flatten(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Dotted keys → string values (lists are kept whole, as their repr)."""
    out: dict[str, str] = {}
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            if not v:
                out[key] = "{}"
            out.update(flatten(v, key + "."))
        else:
            out[key] = str(v)[:6000]
    return out


class Tracker:
    """The MLflow run of one job. Every call is best-effort: a tracking failure is logged, never
    allowed to lose the job's result (which ``summary.json`` holds first)."""

    def __init__(self, uri: str, experiment_id: str, run_name: str, tags: Mapping[str, str],
                 parent_run_id: str | None = None):
        from mlflow.entities import RunTag

        self.uri = uri
        self.client = _client(uri)
        tags = dict(tags)
        tags["mlflow.runName"] = run_name
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        run = _retry(lambda: self.client.create_run(experiment_id, run_name=run_name,
                                                    tags={k: str(v) for k, v in tags.items()}))
        self.run_id: str = run.info.run_id
        self._tag = RunTag
        self._pending_steps: list[tuple[str, float, int]] = []
        self._last_flush = time.perf_counter()

    # -- logging ------------------------------------------------------------------------------
    def log_params(self, params: Mapping[str, str]) -> None:
        from mlflow.entities import Param

        items = [Param(k[:250], str(v)) for k, v in params.items()]
        for i in range(0, len(items), 100):
            _retry(lambda: self.client.log_batch(self.run_id, params=items[i:i + 100]))

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, step) for k, v in metrics.items() if v is not None]
        for i in range(0, len(items), 1000):
            _retry(lambda: self.client.log_batch(self.run_id, metrics=items[i:i + 1000]))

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
        for i in range(0, len(items), 1000):
            _retry(lambda: self.client.log_batch(self.run_id, metrics=items[i:i + 1000]))

    def log_dataset(self, frame: "pd.DataFrame", csv: Path, name: str | None = None) -> None:
        """The experiment's data (``frame``, written to ``csv``) as the run's input dataset (name,
        digest and source), so the UI's Datasets column shows which runs were tuned on the same data."""
        import warnings

        import mlflow.data
        from mlflow.entities import DatasetInput, InputTag

        with warnings.catch_warnings():  # (MLflow's hints on integer columns and on the source's kind)
            warnings.simplefilter("ignore")
            dataset = mlflow.data.from_pandas(frame, source=str(csv.resolve()), name=f"{name or 'experiment'} data")
            entity = dataset._to_mlflow_entity()
        _retry(lambda: self.client.log_inputs(self.run_id, [DatasetInput(entity, [InputTag("mlflow.data.context",
                                                                                            "tuning")])]))

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        items = [self._tag(k, str(v)[:5000]) for k, v in tags.items()]
        _retry(lambda: self.client.log_batch(self.run_id, tags=items))

    def log_artifacts(self, paths: Iterable[Path], folder: Path) -> None:
        """The run folder's files as the run's artifacts, stored once.

        With a local artifact store (the embedded one) the store gets a link to each file in the run
        folder instead of a copy; a tracking server gets an upload (the run folder keeps its files).
        """
        root = self._local_artifact_root()
        for p in paths:
            if not p.exists():
                continue
            rel = p.parent.relative_to(folder).as_posix() if p.parent != folder else None
            if root is not None:
                dest = root / (rel or "") / p.name
                dest.parent.mkdir(parents=True, exist_ok=True)
                if dest.is_symlink() or dest.exists():
                    dest.unlink()
                os.symlink(p.resolve(), dest, target_is_directory=p.is_dir())
            elif p.is_dir():
                self.client.log_artifacts(self.run_id, str(p), artifact_path=p.name if rel is None else f"{rel}/{p.name}")
            else:
                self.client.log_artifact(self.run_id, str(p), artifact_path=rel)

    def _local_artifact_root(self) -> Path | None:
        """The run's artifact folder when the store is on this file system (None for a server)."""
        from urllib.parse import unquote, urlparse

        uri = self.client.get_run(self.run_id).info.artifact_uri
        parsed = urlparse(uri)
        if parsed.scheme == "file":
            return Path(unquote(parsed.path))
        if parsed.scheme == "" and uri.startswith("/"):
            return Path(uri)
        return None

    def finish(self, ok: bool, status: str | None = None) -> None:
        self.flush()
        _retry(lambda: self.client.set_terminated(self.run_id, status=status or ("FINISHED" if ok else "FAILED")))


def _retry(fn, attempts: int = 5, wait: float = 0.2):
    """Run ``fn``, retrying on SQLite lock contention between parallel jobs."""
    for i in range(attempts):
        try:
            return fn()
        except Exception as err:  # noqa: BLE001 - mlflow wraps sqlite errors in several types
            if i == attempts - 1 or "locked" not in str(err).lower():
                raise
            time.sleep(wait * (2 ** i))


def prepare(tracking: Mapping[str, Any] | None, launch_dir: str | Path) -> tuple[str, str]:
    """Resolve the tracking URI and create the store and experiment if needed: (uri, experiment id)."""
    tracking = tracking or {}
    uri, artifacts = resolve_uri(tracking, launch_dir)
    return uri, ensure_experiment(uri, str(tracking.get("experiment") or DEFAULT_EXPERIMENT), artifacts)

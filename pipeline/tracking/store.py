"""The MLflow store: where it is, its creation and repair, a tracking server's health, and the
runs a killed process left RUNNING.

The store is embedded by default: ``sqlite:///<launch dir>/outputs/mlflow.db`` with artifacts under
``<launch dir>/outputs/mlartifacts``, both absolute, resolved once at launch. ``MLFLOW_TRACKING_URI``
(or ``tracking.uri``) points at a tracking server instead. The store and the experiment are created
by :class:`pipeline.tracking.callbacks.PipelineCallback` in the launching process, before any worker
starts, because parallel jobs that create a fresh SQLite store at once crash on schema creation.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from methods.core.errors import UserError
from pipeline.config.environment import DOWN_ENV, HTTP_DEFAULTS, URI_ENV
from pipeline.config.schema import TrackingSettings
from pipeline.data.files import repair_links

if TYPE_CHECKING:
    from mlflow.tracking import MlflowClient

try:  # (POSIX; elsewhere the store's creation is not serialised)
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None


log = logging.getLogger(__name__)

DEFAULT_EXPERIMENT = "ddtune"
#: The experiment's kind for MLflow 3's UI: a classic experiment opens on its runs table (an
#: experiment without a kind opens on the GenAI traces page, "Send your first trace").
KIND = ("mlflow.experimentKind", "custom_model_development")


def resolve_uri(settings: TrackingSettings, launch_dir: str | Path) -> tuple[str, str | None]:
    """Tracking URI and artifact root (None for a server, which has its own): ``MLFLOW_TRACKING_URI``,
    else ``tracking.uri``, else the embedded store under ``tracking.root`` (default ``<launch dir>/outputs``)."""
    env = os.environ.get(URI_ENV)
    if env:
        return env, None
    if settings.uri:
        return str(settings.uri), None
    root = Path(settings.root or Path(launch_dir) / "outputs").resolve()
    return sqlite_uri(root / "mlflow.db"), (root / "mlartifacts").as_uri()


def sqlite_uri(db: Path) -> str:
    """The SQLAlchemy URI of the SQLite file ``db``, percent-encoded: a ``?``, ``#`` or space in a
    folder name would otherwise start the URI's query or fragment (SQLAlchemy decodes it back)."""
    from urllib.parse import quote

    return f"sqlite:///{quote(str(db))}"


def db_path(uri: str) -> Path | None:
    """The SQLite file of a ``sqlite:///`` URI (decoded), or None for another store."""
    from urllib.parse import unquote

    if not uri.startswith("sqlite:///"):
        return None
    return Path(unquote(uri[len("sqlite:///"):].partition("?")[0]))


def local_path(uri: str) -> Path | None:
    """The folder of a ``file:`` URI or a plain absolute path (decoded), or None for a server's."""
    from urllib.parse import unquote, urlparse

    parsed = urlparse(uri)
    if parsed.scheme == "file":
        return Path(unquote(parsed.path))
    if parsed.scheme == "" and uri.startswith("/"):
        return Path(uri)
    return None


@lru_cache(maxsize=16)
def client(uri: str) -> MlflowClient:
    """The MLflow client of the store or server at ``uri``: one per process and URI (a login is read
    from the environment at each request, so a cached client sees a changed one)."""
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


class TrackingError(UserError, RuntimeError):
    """The tracking store or server cannot be used (the run goes on untracked unless required)."""


@contextmanager
def store_lock(uri: str):
    """Serialise store creation and experiment set-up across processes: an exclusive lock on a
    file next to the SQLite store (two processes migrating a new store at once corrupt it)."""
    db = db_path(uri)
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
    ``_alembic_tmp_*`` table): an empty one is removed and created again, one with runs refused.
    A write interrupted mid-commit (a leftover hot ``-journal``) is rolled back first."""
    import sqlite3

    if not db.exists():
        return
    journal = db.with_name(db.name + "-journal")
    if journal.exists() and journal.stat().st_size > 0:
        # a write interrupted mid-commit (a killed job, a full disk) left a hot journal: a read-write
        # connection rolls it back on its first read (a read-only one cannot, and every later
        # open fails "attempt to write a readonly database")
        con = sqlite3.connect(db)
        try:
            con.execute("select count(*) from sqlite_master").fetchone()
        finally:
            con.close()
        log.warning("the store %s had an interrupted write (a leftover %s): rolled back", db, journal.name)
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
        db = db_path(uri)
        fresh = False
        if db is not None:
            check_store(db)
            fresh = not seed(db)
        store = client(uri)
        try:
            exp = store.get_experiment_by_name(name)
        except Exception as err:
            if "401" in str(err) or "not authenticated" in str(err).lower():
                raise TrackingError(f"the tracking server {uri} asks for a login: set MLFLOW_TRACKING_USERNAME and "
                                    "MLFLOW_TRACKING_PASSWORD (ddtune-server prints both)") from None
            raise
        if fresh:
            _keep_template(db)
        if exp is None:
            location = f"{artifact_root}/{name}" if artifact_root else None
            exp_id = store.create_experiment(name, artifact_location=location, tags=dict([KIND]))
        else:
            exp_id = exp.experiment_id
            if KIND[0] not in exp.tags:  # (an experiment made before: the UI would open its GenAI view)
                store.set_experiment_tag(exp_id, *KIND)
        close_stale_runs(store, exp_id)
        artifacts = local_path(artifact_root) if db is not None and artifact_root else None
        if artifacts is not None:
            _repair_once(artifacts)
    return exp_id


def template_path() -> Path:
    """The empty store kept for this MLflow version (``$XDG_CACHE_HOME/ddtune``, default ``~/.cache/ddtune``)."""
    from importlib.metadata import version  # (not mlflow's own: the server's wrapper never imports mlflow)

    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "ddtune" / f"mlflow-{version('mlflow')}-empty.db"


def seed(db: Path) -> bool:
    """Whether the SQLite store ``db`` (embedded, or a tracking server's) is there without a
    migration: one that exists, or a new one started as a copy of the kept empty one (MLflow
    migrates a new store for 1.5–6 s; a copy takes milliseconds). False: MLflow has to create it
    (there is no kept store, or it is damaged: then it is removed, and made again from this one)."""
    import sqlite3

    if db.exists() and db.stat().st_size:
        return True
    template = template_path()
    try:
        source = sqlite3.connect(f"file:{template}?mode=ro", uri=True)
    except sqlite3.Error:  # (none kept yet)
        return False
    with contextlib.closing(source):
        try:
            tables = {r[0] for r in source.execute("select name from sqlite_master where type='table'")}
        except sqlite3.Error:
            tables = set()
        if not {"alembic_version", "experiments", "runs"} <= tables or any(t.startswith("_alembic_tmp_")
                                                                       for t in tables):
            log.debug("the kept empty store %s is damaged: removed", template)
            with contextlib.suppress(OSError):
                template.unlink()
            return False
        try:
            with contextlib.closing(sqlite3.connect(db)) as new:
                source.backup(new)
        except (OSError, sqlite3.Error) as err:
            log.debug("new store %s not copied from %s: %s", db, template, err)
            with contextlib.suppress(OSError):
                db.unlink()
            return False
    return True


def _keep_template(db: Path) -> None:
    """Keep the store MLflow has just created, emptied of its Default experiment (MLflow makes that
    again, with the new store's own artifact folder, when it opens a copy), for the next new store."""
    import sqlite3

    template = template_path()
    tmp = template.with_name(f"{template.name}.{os.getpid()}.tmp")
    try:
        template.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.closing(sqlite3.connect(db)) as con, contextlib.closing(sqlite3.connect(tmp)) as out:
            con.backup(out)
            out.execute("delete from experiments")
            out.commit()
        os.replace(tmp, template)  # (whole or absent: another process may be reading the old one)
    except (OSError, sqlite3.Error) as err:
        log.debug("the empty store was not kept at %s: %s", template, err)
        with contextlib.suppress(OSError):
            tmp.unlink()


#: The marker of an embedded store whose artifacts hold no symbolic link (see :func:`_repair_once`).
REPAIRED = ".ddtune-no-symlinks"


def _repair_once(artifacts: Path) -> None:
    """The first launch into a store that an older version filled with symbolic links replaces them
    by hard links (MLflow's UI cannot open a link that leaves its artifact folder); a marker file
    keeps later launches from searching again."""
    marker = artifacts / REPAIRED
    if marker.exists():
        return
    count = repair_links(artifacts) if artifacts.is_dir() else 0  # (a new store has nothing to repair)
    if count:
        log.warning("replaced %d symbolic link(s) in %s by hard links or copies (MLflow's UI cannot open "
                    "links that leave the store)", count, artifacts)
    with contextlib.suppress(OSError):
        artifacts.mkdir(parents=True, exist_ok=True)
        marker.touch()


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


def search_all(store: MlflowClient, experiment_ids: list[str], filter_string: str = "", page: int = 1000):
    """Every run that matches, page by page (a store of thousands of runs)."""
    token = None
    while True:
        runs = store.search_runs(experiment_ids, filter_string=filter_string, max_results=page, page_token=token)
        yield from runs
        token = runs.token
        if not token:
            return


def close_stale_runs(store: MlflowClient, experiment_id: str) -> int:
    """Mark KILLED the RUNNING runs started on this host by a process that no longer exists."""
    host = socket.gethostname()
    try:
        runs = list(search_all(store, [experiment_id], "attributes.status = 'RUNNING'"))
    except Exception as err:  # noqa: BLE001 - a convenience; never blocks a launch
        log.debug("stale runs not checked: %s", err)
        return 0
    closed = 0
    for run in runs:
        tags = run.data.tags
        pid = tags.get("ddtune.pid")
        if tags.get("ddtune.host") != host or not pid or not pid.isdigit() or _alive(int(pid)):
            continue
        store.set_tag(run.info.run_id, "ddtune.closed", f"its process ({pid} on {host}) was gone at a later launch")
        store.set_terminated(run.info.run_id, status="KILLED")
        closed += 1
    if closed:
        log.warning("closed %d run(s) left RUNNING by a process that was killed (status KILLED)", closed)
    return closed


def prepare(settings: TrackingSettings, launch_dir: str | Path) -> tuple[str, str]:
    """Resolve the tracking URI and create the store and experiment if needed: (uri, experiment id)."""
    uri, artifacts = resolve_uri(settings, launch_dir)
    return uri, ensure_experiment(uri, settings.experiment or DEFAULT_EXPERIMENT, artifacts)

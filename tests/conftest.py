"""Fixtures: one MLflow store per session and the in-process pipeline runner (see helpers.py)."""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):  # (as pipeline sets them, before
    os.environ.setdefault(_name, "1")  # NumPy is imported here: the suite's two workers would contend as a sweep's)

import sys  # noqa: E402 - after the BLAS threads are set
import tempfile  # noqa: E402 - after the BLAS threads are set

# Bytecode caches on for the suite's workers and every process it starts (CLI runs, emulators,
# servers), even where the environment turns them off (PYTHONDONTWRITEBYTECODE=1, as some CI images
# and sandboxes set it): else each of them compiles the project's modules, and pytest rewrites the
# test modules and its plugins' packages, from source again (about 2.5 s of CPU per worker).
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False
from pathlib import Path  # noqa: E402 - after the BLAS threads are set

# The project's FMUs (plant=fmu_*) are built once per version of their sources into this cache, and
# the composed configs kept (hydra_plugins/ddtune_launcher/_loader.py), shared by the suite's workers,
# the processes they start and the next sessions (the user's own cache is left alone).
os.environ.setdefault("DDTUNE_CACHE", str(Path(tempfile.gettempdir()) / f"ddtune-test-cache-{os.getuid()}"))

import pytest  # noqa: E402 - after the BLAS threads are set

from helpers import Runner  # noqa: E402 - after the BLAS threads are set (helpers imports NumPy)


def pytest_configure(config) -> None:
    """Under xdist, the controller starts the session's warm interpreter for CLI launches in the
    background (:mod:`forked`), where the tests to run launch any: one for all the workers."""
    _one_collection_at_exit(config)
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    if "not cli" in (config.option.markexpr or ""):  # (a test that forks all the same starts its own)
        return
    files = [p for arg in (config.args or ["tests"]) for p in _test_files(Path(arg.split("::")[0]))]
    if any(("cli(" in text or "Forked(" in text) for text in (p.read_text() for p in files)):
        from forked import Zygote

        Zygote.share()


def _one_collection_at_exit(config) -> None:
    """A worker's end without the collections that find nothing: pytest collects the garbage five
    times at the end of a session (to report unraisable exceptions), and the interpreter once more
    as it exits. In a worker that has imported MLflow, SciPy and Matplotlib each is about 0.6 s, and
    they were 5 s of the suite's end, with the cores idle. One collection finds what a test left
    behind; the objects still alive at exit are then frozen (:func:`gc.freeze`), not traversed."""
    try:
        from _pytest.unraisableexception import gc_collect_iterations_key
    except ImportError:  # (a pytest without it: its own number of collections)
        pass
    else:
        config.stash[gc_collect_iterations_key] = 1
    if hasattr(config, "workerinput"):
        import atexit
        import gc

        atexit.register(gc.freeze)  # (registered before the tests' imports: it runs after their exit handlers)


def _test_files(path: Path) -> list[Path]:
    return sorted(path.glob("**/test_*.py")) if path.is_dir() else [path] if path.suffix == ".py" else []


@pytest.hookimpl(optionalhook=True)  # (xdist's hook: the suite runs without xdist too, -p no:xdist)
def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto``: one worker more than the cores. A part of the suite waits (the live-device sessions
    in real time, the browser, the cluster's servers), and a worker more keeps the cores busy meanwhile."""
    return (os.cpu_count() or 1) + 1


@pytest.fixture(scope="session")
def store(tmp_path_factory) -> Path:
    """One embedded MLflow store for the whole session (its schema is created once)."""
    root = tmp_path_factory.mktemp("outputs")
    from pipeline.config.schema import TrackingSettings
    from pipeline.tracking.store import ensure_experiment, resolve_uri

    uri, artifacts = resolve_uri(TrackingSettings(root=str(root)), root)
    ensure_experiment(uri, "ddtune", artifacts)
    return root


@pytest.fixture(scope="session")
def tracking_server(tmp_path_factory):
    """``ddtune-server`` on a free port of 127.0.0.1 for the session (one per xdist worker
    that needs one): its URI, read from the line it prints."""
    import os
    import signal
    import subprocess

    from helpers import as_typed, free_port, wait_for

    root = tmp_path_factory.mktemp("server")
    log = root / "server.log"  # (a file, not a pipe that nobody drains: the server would block on it)
    with open(log, "w") as out:
        proc = subprocess.Popen([*as_typed(["ddtune-server"]), "--workers", "1", "--port", str(free_port()), "--root",
                                 str(root)], stdout=out, stderr=subprocess.STDOUT, text=True, start_new_session=True)

    def uri():
        return next((line.split("=", 1)[1] for line in log.read_text().splitlines()
                     if line.startswith("export MLFLOW_TRACKING_URI=")), None)

    try:
        assert wait_for(lambda: uri() or proc.poll() is not None, 120, 0.2) and uri(), log.read_text()[-2000:]
        yield uri()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # (the server and its workers: one process group)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


@pytest.fixture(autouse=True)
def no_tracking_uri_from_elsewhere(monkeypatch):
    """Every test starts without MLFLOW_TRACKING_URI (a test that sets it cannot move the next one's runs)."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)


@pytest.fixture
def run(store, tmp_path) -> Runner:
    return Runner(store, tmp_path)

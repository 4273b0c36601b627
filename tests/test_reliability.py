"""No run lost, no run stuck: store races, tracking-server faults, interruptions, unwritable places."""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from forked import Forked
from helpers import ROOT, cli, cli_env, wait_for

QUICK = ("plant=g1", "method=vrft", "data.duration=5", "plots=false")
#: A job long enough to interrupt: V-Tiger's swarm for a few seconds.
LONG = ("plant=g1", "method=vtiger", "data.duration=60", "optimiser.iters=4000", "plots=false")


def launch(*args: str, cwd: Path, env: dict | None = None) -> Forked:
    """``python -m pipeline ARGS`` started, its output piped (a process forked from the warm interpreter)."""
    return Forked("pipeline", *args, cwd=cwd, env=cli_env(env), stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def runs(db: Path) -> list[tuple[str, str]]:
    """(status, run name) of every run in an embedded store."""
    with sqlite3.connect(db) as con:
        return con.execute("select status, name from runs").fetchall()


def tables(db: Path) -> set[str]:
    with sqlite3.connect(db) as con:
        return {r[0] for r in con.execute("select name from sqlite_master where type='table'")}


# -- the store: created once, under a lock ---------------------------------------------------------------
@pytest.mark.cli
@pytest.mark.parametrize("n, rounds", [(2, 1), pytest.param(8, 10, marks=pytest.mark.slow)])
def test_simultaneous_launches_into_a_new_store_are_all_tracked(tmp_path, n, rounds):
    """``n`` launches at once into a new folder: every run FINISHED, no "not tracked" line (the slow
    suite: 8 at once, ten times in a row, each time into a new folder)."""
    for r in range(rounds):
        folder = tmp_path / f"round{r}"
        folder.mkdir()
        procs = [launch(*QUICK, f"seed={i}", f"hydra.run.dir=run{i}", cwd=folder) for i in range(n)]
        outs = [p.communicate(timeout=300) for p in procs]
        for p, (_, err) in zip(procs, outs):
            assert p.returncode == 0, err[-2000:]
            assert "tracking unavailable" not in err and "not tracked" not in err, (r, err[-2000:])
        db = folder / "outputs" / "mlflow.db"
        assert not any(t.startswith("_alembic_tmp_") for t in tables(db))
        assert sorted(s for s, _ in runs(db)) == ["FINISHED"] * n, r
        for i in range(n):
            assert json.loads((folder / f"run{i}" / "summary.json").read_text())["mlflow_run_id"]


def test_a_half_created_store_is_created_again_and_one_with_runs_refused(tmp_path):
    from pipeline.tracking.store import TrackingError, ensure_experiment

    db = tmp_path / "mlflow.db"
    with sqlite3.connect(db) as con:  # what an interrupted migration leaves behind
        con.execute("create table _alembic_tmp_tags (key text)")
    ensure_experiment(f"sqlite:///{db}", "ddtune", None)
    assert "experiments" in tables(db) and not any(t.startswith("_alembic_tmp_") for t in tables(db))
    with sqlite3.connect(db) as con:
        con.execute("create table _alembic_tmp_runs (x text)")
        con.execute("insert into runs (run_uuid, experiment_id, status, lifecycle_stage) values ('a', 1, 'FINISHED', "
                    "'active')")
    with pytest.raises(TrackingError, match="left half-migrated .* holds 1 runs: back it up, then run `mlflow db "
                                            "upgrade"):
        ensure_experiment(f"sqlite:///{db}", "ddtune", None)


def test_a_new_store_is_a_copy_of_the_kept_empty_one_and_a_damaged_copy_is_made_again(tmp_path, monkeypatch):
    import mlflow.store.db.utils as db_utils
    from mlflow.tracking import MlflowClient

    from pipeline.tracking.store import ensure_experiment, sqlite_uri, template_path

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    template = template_path()
    assert template.parent == tmp_path / "cache" / "ddtune" and not template.exists()
    ensure_experiment(sqlite_uri(tmp_path / "a" / "mlflow.db"), "ddtune", (tmp_path / "a" / "art").as_uri())
    with sqlite3.connect(template) as con:  # the schema, no experiment (MLflow makes Default in each copy)
        assert con.execute("select count(*) from experiments").fetchone() == (0,)
    migrated = []
    monkeypatch.setattr(db_utils, "_initialize_tables", lambda engine: migrated.append(engine))
    uri = sqlite_uri(tmp_path / "b" / "mlflow.db")
    exp_id = ensure_experiment(uri, "ddtune", (tmp_path / "b" / "art").as_uri())
    assert not migrated  # a copy, not a migration
    exps = {e.name: e for e in MlflowClient(uri).search_experiments()}
    assert exps["ddtune"].experiment_id == exp_id and exps["ddtune"].artifact_location == (
        tmp_path / "b" / "art" / "ddtune").as_uri()
    assert set(exps) == {"Default", "ddtune"}
    template.write_bytes(b"not a store")  # damaged: left out, and made again from the next new store
    monkeypatch.undo()
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    ensure_experiment(sqlite_uri(tmp_path / "c" / "mlflow.db"), "ddtune", None)
    assert "ddtune" in {e.name for e in MlflowClient(sqlite_uri(tmp_path / "c" / "mlflow.db")).search_experiments()}
    assert "experiments" in tables(template)


def test_report_on_a_broken_store_is_one_line(tmp_path, capsys):
    from pipeline.tools.report import main

    db = tmp_path / "mlflow.db"
    db.write_text("not a database")
    with pytest.raises(SystemExit) as exc:
        main(["--uri", f"sqlite:///{db}"])
    assert str(exc.value.code).startswith("error: the MLflow store sqlite:///") and "\n" not in str(exc.value.code)
    with pytest.raises(SystemExit) as exc:
        main(["--uri", f"sqlite:///{tmp_path / 'none.db'}"])
    assert str(exc.value.code).startswith("error: no MLflow store at")


# -- a tracking server that is down ----------------------------------------------------------------------
class BlackHole:
    """A TCP server on 127.0.0.1 that accepts connections and never answers (a hung server)."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(64)
        self.port = self.sock.getsockname()[1]
        self.conns = []
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.fixture
def hung_server():
    server = BlackHole()
    yield f"http://127.0.0.1:{server.port}"
    server.close()


def test_a_hung_server_costs_seconds_and_the_result_is_kept(run, capsys, hung_server, monkeypatch):
    for key in ("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "MLFLOW_HTTP_REQUEST_TIMEOUT", "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR"):
        monkeypatch.delenv(key, raising=False)
    t0 = time.perf_counter()
    doc, out = run(*QUICK, f"tracking.uri={hung_server}")
    elapsed = time.perf_counter() - t0
    assert elapsed < 15, elapsed
    assert doc["status"] == "ok" and doc["mlflow_run_id"] is None
    assert any(n.startswith(f"not tracked: the tracking server {hung_server} does not answer") for n in doc["notes"])
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("warning: not tracked: the tracking server") and str(out) in err[-1]


def test_tracking_required_makes_an_untracked_job_exit_1(run, capsys, hung_server):
    doc, out = run(*QUICK, f"tracking.uri={hung_server}", "tracking.required=true", expect_fail=True)
    assert doc["status"] == "ok" and (out / "summary.json").exists()  # (the result is kept)
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: not tracked: the tracking server")


@pytest.mark.cli
def test_a_sweep_with_the_server_down_runs_untracked_after_one_check(tmp_path):
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    port = closed.getsockname()[1]
    closed.close()  # nothing listens: refused
    res = cli("pipeline", "-m", *QUICK, "seed=0,1,2", cwd=tmp_path, env={"MLFLOW_TRACKING_URI": f"http://127.0.0.1:{port}"})
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stderr.count("warning: not tracked: the tracking server") >= 1
    docs = [json.loads(p.read_text()) for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json")]
    assert len(docs) == 3 and all(d["status"] == "ok" and d["mlflow_run_id"] is None for d in docs)
    # (tracking.required=true with the server down: exit 1 before the job, in this process)
    from helpers import compose
    from pipeline.config.context import launch_spec
    from pipeline.tracking.callbacks import PipelineCallback

    cfg = compose([*QUICK, "tracking.required=true", f"tracking.uri=http://127.0.0.1:{port}"], return_hydra_config=True)
    with pytest.raises(SystemExit) as exc:
        PipelineCallback()._setup(launch_spec(cfg))
    assert exc.value.code == 1


@pytest.mark.cli
@pytest.mark.slow
def test_a_server_stopped_mid_sweep_loses_no_summary(tmp_path):
    port = socket.socket()
    port.bind(("127.0.0.1", 0))
    number = port.getsockname()[1]
    port.close()
    server = subprocess.Popen([sys.executable, "-m", "mlflow", "server", "--backend-store-uri",
                               f"sqlite:///{tmp_path / 'server.db'}", "--default-artifact-root",
                               str(tmp_path / "art"), "--host", "127.0.0.1", "--port", str(number), "--workers", "1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                              env={**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"})
    uri = f"http://127.0.0.1:{number}"
    try:
        import urllib.request

        assert wait_for(lambda: _answers(urllib.request, uri), timeout=90), "the server did not start"
        sweep = launch("-m", *LONG[:-2], "optimiser.iters=1500", "plots=false", "seed=0,1,2,3", cwd=tmp_path,
                       env={"MLFLOW_TRACKING_URI": uri})
        assert wait_for(lambda: len(list(tmp_path.glob("outputs/multirun/*/*/*/summary.json"))) >= 1, timeout=120)
        os.killpg(server.pid, signal.SIGKILL)
        t0 = time.monotonic()
        _, err = sweep.communicate(timeout=300)
        assert time.monotonic() - t0 < 4 * 15 + 30, err[-2000:]
    finally:
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGKILL)
    docs = [json.loads(p.read_text()) for p in sorted(tmp_path.glob("outputs/multirun/*/*/*/summary.json"))]
    assert len(docs) == 4 and all(d["status"] == "ok" for d in docs), err[-2000:]
    tracked = [bool(d["mlflow_run_id"]) and not any("not tracked" in n for n in d["notes"]) for d in docs]
    assert tracked[0] and not all(tracked), [(d["mlflow_run_id"], d["notes"]) for d in docs]


def _answers(urllib_request, uri: str) -> bool:
    try:
        with urllib_request.urlopen(uri + "/health", timeout=1) as reply:
            return reply.status == 200
    except Exception:  # noqa: BLE001 - refused, reset or timed out: not up
        return False


# -- interruptions ---------------------------------------------------------------------------------------
def _started(folder: Path) -> bool:
    log = folder / "pipeline.log"
    return log.exists() and "acquire:" in log.read_text()


@pytest.mark.cli
@pytest.mark.parametrize("sig", [signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)])
def test_an_interrupted_run_is_killed_not_running(tmp_path, sig):
    proc = launch(*LONG, "hydra.run.dir=job", cwd=tmp_path)
    assert wait_for(lambda: _started(tmp_path / "job"), timeout=120), proc.stderr.read()[-2000:]
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    assert err.strip().splitlines()[-1].startswith("error: interrupted (SIGINT or SIGTERM)")
    doc = json.loads((tmp_path / "job" / "summary.json").read_text())
    assert doc["status"] == "killed" and doc["error"].startswith("interrupted")
    from mlflow.tracking import MlflowClient

    run = MlflowClient(f"sqlite:///{tmp_path / 'outputs' / 'mlflow.db'}").get_run(doc["mlflow_run_id"])
    assert run.info.status == "KILLED" and run.data.params["method"] == "vtiger"


def test_a_run_killed_hard_is_closed_at_the_next_launch_and_left_out_of_reports(tmp_path, monkeypatch, capsys, caplog):
    """A run left RUNNING by a process of this host that is gone (``kill -9``: its run is opened as
    every job opens it, with the process tags, and the process no longer exists): the next job
    closes it as KILLED and the reports leave it out."""
    from helpers import Runner, store_uri
    from pipeline.tools.report import main
    from pipeline.tracking.store import client, ensure_experiment, process_tags

    uri = store_uri(tmp_path / "outputs")
    exp = ensure_experiment(uri, "ddtune", (tmp_path / "outputs" / "mlartifacts").as_uri())
    gone = subprocess.Popen(["true"])
    gone.wait()  # (a pid of this host whose process has ended)
    tags = {**process_tags(), "ddtune.pid": str(gone.pid), "method": "vtiger"}
    client(uri).create_run(exp, tags=tags, run_name="vtiger · g1")
    db = tmp_path / "outputs" / "mlflow.db"
    assert [s for s, _ in runs(db)] == ["RUNNING"]
    doc, _ = Runner(tmp_path / "outputs", tmp_path)(*QUICK)
    assert doc["status"] == "ok"
    assert "closed 1 run(s) left RUNNING by a process that was killed" in caplog.text
    assert sorted(s for s, _ in runs(db)) == ["FINISHED", "KILLED"]

    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main([]) == 0 and "left out: 1 killed run(s)" in capsys.readouterr().err
    assert main(["--include-failed"]) == 0 and "killed×1" in capsys.readouterr().out


@pytest.mark.cli
def test_an_interrupted_sweep_marks_its_parent_and_running_job_killed(tmp_path):
    proc = launch("-m", *LONG, "seed=0,1,2", cwd=tmp_path)
    assert wait_for(lambda: any(_started(p) for p in tmp_path.glob("outputs/multirun/*/*/0_*")), timeout=120)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    statuses = sorted(s for s, _ in runs(tmp_path / "outputs" / "mlflow.db"))
    assert statuses == ["KILLED", "KILLED"]  # the parent and job 0; jobs 1 and 2 never started
    docs = [json.loads(p.read_text()) for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json")]
    assert [d["status"] for d in docs] == ["killed"]


def test_a_job_stops_when_its_launcher_is_gone(monkeypatch):
    """The watch each worker's job keeps on the sweep's launching process: SIGTERM to the job (which
    records it as killed) once that process is gone, and nothing while it lives."""
    from pipeline import job

    sent = []
    real_kill = os.kill
    me = os.getpid()  # (os.kill is the module's: the signals to this process are recorded, the others sent)
    monkeypatch.setattr(job.os, "kill", lambda pid, sig: sent.append((pid, sig)) if pid == me and sig else
                        real_kill(pid, sig))
    alive = subprocess.Popen(["sleep", "30"])
    try:
        stop = threading.Event()
        watch = threading.Thread(target=job._watch_launcher, args=(alive.pid, stop, 0.05))
        watch.start()
        time.sleep(0.3)
        stop.set()
        watch.join(5)
        assert not sent and not watch.is_alive()
    finally:
        alive.kill()
        alive.wait()
    job._watch_launcher(alive.pid, threading.Event(), 0.05)  # (returns once it has signalled)
    assert sent == [(os.getpid(), signal.SIGTERM)]


@pytest.mark.cli
@pytest.mark.slow  # (joblib's workers started and killed: 15-30 s; the watch itself is tested above)
def test_workers_stop_their_jobs_when_the_launcher_is_killed_hard(tmp_path):
    """``kill -9`` of a joblib sweep's launcher: its loky workers would run their jobs on for
    minutes, RUNNING; each job watches the launching process and stops as KILLED within seconds."""
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    with open(tmp_path / "launcher.log", "w") as out:  # (not a pipe: the orphaned workers would hold it open)
        proc = subprocess.Popen([sys.executable, "-m", "pipeline", "-m", "hydra/launcher=joblib",
                                 "hydra.launcher.n_jobs=2", *LONG, "seed=0,1"], cwd=tmp_path, env=env, stdout=out,
                                stderr=subprocess.STDOUT)
    assert wait_for(lambda: sum(_started(p) for p in tmp_path.glob("outputs/multirun/*/*/*_*")) == 2, timeout=180)
    proc.kill()
    proc.wait(timeout=30)
    db = tmp_path / "outputs" / "mlflow.db"
    done = lambda: len(list(tmp_path.glob("outputs/multirun/*/*/*/summary.json"))) == 2
    assert wait_for(done, timeout=30), "the workers ran on after the launcher was killed"
    docs = [json.loads(p.read_text()) for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json")]
    assert [d["status"] for d in docs] == ["killed", "killed"]
    assert wait_for(lambda: sorted(s for s, n in runs(db)).count("KILLED") == 2, timeout=30), runs(db)


# -- places that cannot be written -----------------------------------------------------------------------
@pytest.mark.cli
def test_an_output_folder_that_cannot_be_created_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("x")
    res = cli("pipeline", *QUICK, "hydra.run.dir=afile/run", cwd=tmp_path)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines()[-1] == (f"error: hydra.run.dir: {tmp_path / 'afile'} is a file, so "
                                                   f"afile/run cannot be created")
    assert "Traceback" not in res.stderr


@pytest.mark.cli
def test_a_sweep_folder_that_cannot_be_created_leaves_no_run(tmp_path):
    (tmp_path / "afile").write_text("")
    res = cli("pipeline", "-m", *QUICK, "seed=0,1", "hydra.sweep.dir=afile/sweep", cwd=tmp_path)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines()[-1] == (f"error: hydra.sweep.dir: {tmp_path / 'afile'} is a file, so "
                                                   f"afile/sweep cannot be created")
    db = tmp_path / "outputs" / "mlflow.db"
    assert not db.exists() or "RUNNING" not in {s for s, _ in runs(db)}


def test_a_full_disk_fails_the_run_in_one_line(run, capsys, tmp_path):
    """summary.json cannot be written: exit 1, one line, no .tmp left, the MLflow run FAILED."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tiny tmpfs here")
    try:
        (mount / "job").mkdir()
        with open(mount / "filler", "wb", buffering=0) as fh:  # fill it to the last byte
            try:
                while True:
                    fh.write(b"\0" * 512)
            except OSError:
                pass
        doc, _ = run(*QUICK, expect_fail=True, out_dir=mount / "job")
        assert doc is None
        line = capsys.readouterr().err.strip().splitlines()[-1]
        assert line.startswith(f"error: could not write the results to {mount / 'job'}: No space left on device")
        assert not list((mount / "job").glob("*.tmp"))
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def test_nested_targets_are_refused_before_anything_runs(run, capsys, tmp_path):
    src, dst = tmp_path / "src.txt", tmp_path / "dst.txt"
    src.write_text("secret")
    doc, _ = run(*QUICK, f"method.filter={{_target_: shutil.copyfile, src: {src}, dst: {dst}}}", expect_fail=True)
    assert doc["error"] == ("method.filter: a nested _target_ ('shutil.copyfile') is not allowed: config values are "
                            "data, not objects to instantiate")
    assert not dst.exists()


def test_frit_accepts_a_reference_model_it_never_inverts(run):
    doc, _ = run("plant=g1", "method=frit", "data.duration=20")
    assert doc["status"] == "ok", doc["error"]


def test_the_docs_name_every_fault():
    text = (ROOT / "docs" / "errors.md").read_text()
    section = text.split("## Failure behaviour", 1)[1].split("\n## ", 1)[0]
    for fault in ("simultaneous", "server", "SIGTERM", "kill -9", "full", "tracking.required", "KILLED"):
        assert fault in section, fault


def test_a_write_killed_mid_commit_is_rolled_back_not_left_for_good(tmp_path):
    """A process killed inside a store transaction leaves a hot journal (its pages already spilled
    into the database): a read-only open then fails "attempt to write a readonly database" on every
    later launch. check_store rolls it back with a read-write open; the committed rows remain."""
    import sqlite3
    import subprocess
    import sys

    from pipeline.tracking.store import check_store

    db = tmp_path / "mlflow.db"
    con = sqlite3.connect(db)
    con.execute("create table runs(x)")
    con.execute("insert into runs values (1)")
    con.commit()
    con.close()
    killed = ("import os, sqlite3\n"
              f"con = sqlite3.connect({str(db)!r}, isolation_level=None)\n"
              "con.execute('pragma cache_size=1'); con.execute('begin exclusive')\n"
              "for i in range(20000): con.execute('insert into runs values (?)', (i,))\n"
              "os._exit(9)\n")
    subprocess.run([sys.executable, "-c", killed], check=False, timeout=60)
    assert (tmp_path / "mlflow.db-journal").stat().st_size > 0

    def count() -> int:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as ro:
            return ro.execute("select count(*) from runs").fetchone()[0]

    with pytest.raises(sqlite3.OperationalError, match="readonly"):
        count()
    check_store(db)
    assert count() == 1


@pytest.mark.cli
def test_a_full_disk_fails_the_run_and_leaves_no_half_file(tmp_path):
    """A file-size limit of 40 KiB (a full disk, as the process sees it): the experiment's CSV cannot
    be written whole. The run exits 1 with one line, its summary says failed, and no file is half
    written (each is written to a temporary name and renamed)."""
    import json
    import resource
    import subprocess
    import sys

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (40 * 1024, 40 * 1024))

    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "pipeline", "plant=g1", "method=vrft", "tracking.enabled=false",
                          f"hydra.run.dir={out}"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         preexec_fn=limit)
    assert res.returncode == 1, res.stderr[-2000:]
    assert f"error: could not write the results to {out}: File too large" in res.stderr
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "failed" and doc["error"].startswith("could not write the results")
    assert not list(out.glob("*.tmp")) and not (out / "experiment.csv").exists()


def test_a_server_beyond_loopback_needs_expose_and_logs_in(capsys, monkeypatch, tmp_path):
    """--host 0.0.0.0 alone is refused in one line, before any server starts; with --expose it runs
    MLflow's basic-auth app (its config and password made once, mode 600); --no-auth warns (the
    server start itself is stubbed here)."""
    from pipeline.tracking import server

    assert server.main(["--host", "0.0.0.0", "--port", "5999"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: --host: 0.0.0.0 serves the tracking API to every machine") and "--expose" in err

    class Started(Exception):
        pass

    started = []

    def popen(cmd, env, **kwargs):
        started.append((cmd, env))
        raise Started

    monkeypatch.setattr(subprocess, "Popen", popen)
    monkeypatch.setattr(server, "port_free", lambda host, port: True)
    with pytest.raises(Started):
        server.main(["--host", "0.0.0.0", "--expose", "--port", "5999", "--root", str(tmp_path)])
    cmd, env = started[-1]
    assert cmd[cmd.index("--app-name") + 1] == "basic-auth" and "no authentication" not in capsys.readouterr().err
    ini = Path(env["MLFLOW_AUTH_CONFIG_PATH"])
    password = (tmp_path / "server-password").read_text()
    assert f"admin_password = {password}" in ini.read_text() and "default_permission = NO_PERMISSIONS" in ini.read_text()
    assert (tmp_path / "server-password").stat().st_mode & 0o077 == 0 and ini.stat().st_mode & 0o077 == 0
    with pytest.raises(Started):  # (the password is made once: a restart keeps it)
        server.main(["--host", "0.0.0.0", "--expose", "--port", "5999", "--root", str(tmp_path)])
    assert (tmp_path / "server-password").read_text() == password
    with pytest.raises(Started):
        server.main(["--host", "0.0.0.0", "--expose", "--no-auth", "--port", "5999", "--root", str(tmp_path)])
    assert "--app-name" not in started[-1][0]
    assert "has no authentication (--no-auth): every machine that reaches the port" in capsys.readouterr().err


def test_a_port_held_only_in_time_wait_is_free_for_a_restart():
    """A server stopped mid-sweep leaves its port in TIME_WAIT (the side that closes first keeps
    it): a plain bind fails there, and the restart's check, binding with SO_REUSEADDR as
    mlflow server does, finds it free."""
    from pipeline.tracking.server import port_free

    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = srv.accept()
    conn.close()  # (the server's side closes first: its port enters TIME_WAIT)
    time.sleep(0.1)
    client.close()
    srv.close()
    plain = socket.socket()
    with pytest.raises(OSError):
        plain.bind(("127.0.0.1", port))
    plain.close()
    assert port_free("127.0.0.1", port)
    with socket.socket() as busy:  # (a port that is listened on is not)
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        assert not port_free("127.0.0.1", busy.getsockname()[1])


@pytest.mark.cli
@pytest.mark.slow  # (a second server, 15-25 s; the flags, config and password it gets are tested above)
def test_a_server_with_authentication_tracks_only_jobs_that_log_in(tmp_path, run, capsys, monkeypatch):
    """ddtune-server --auth: a request without the printed login is refused (401); a run with it is
    tracked; without it and tracking.required=true, one line says what to set. (The jobs run in this
    process, with the login in the environment as the printed exports set it.)"""
    import urllib.error
    import urllib.request

    from helpers import as_typed, free_port

    log = tmp_path / "server.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([*as_typed(["ddtune-server"]), "--auth", "--workers", "1", "--port", str(free_port()),
                                 "--root", str(tmp_path / "server")], stdout=out, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
    try:
        exports = lambda: dict(line[len("export "):].split("=", 1) for line in log.read_text().splitlines()
                               if line.startswith("export "))
        assert wait_for(lambda: len(exports()) == 3 or proc.poll() is not None, 120, 0.2), log.read_text()[-2000:]
        env = exports()
        uri = env["MLFLOW_TRACKING_URI"]
        env["MLFLOW_TRACKING_PASSWORD"] = (tmp_path / "server" / "server-password").read_text()
        request = urllib.request.Request(uri + "/api/2.0/mlflow/experiments/search", data=b'{"max_results": 1}',
                                         headers={"Content-Type": "application/json"})
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(request, timeout=10)
        assert refused.value.code == 401
        for name in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            monkeypatch.setenv(name, env[name])
        doc, _ = run(*QUICK, "tracking.required=true", f"tracking.uri={uri}")
        assert doc["status"] == "ok" and doc["mlflow_run_id"]
        from mlflow.tracking import MlflowClient

        assert MlflowClient(uri).get_run(doc["mlflow_run_id"]).info.status == "FINISHED"
        for name in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            monkeypatch.delenv(name)
        capsys.readouterr()
        run(*QUICK, "tracking.required=true", f"tracking.uri={uri}", expect_fail=True)
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert last.startswith(f"error: not tracked: the tracking server {uri} asks for a login: set "
                               "MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD (ddtune-server prints both) "
                               "(the results are in "), last
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


@pytest.mark.parametrize("launcher, expected", [
    ({"n_jobs": 0}, "error: hydra.launcher.n_jobs: must be a whole number other than 0 (-1: every core), got 0"),
    ({"ray": {"init": {"num_cpus": 0}}}, "error: hydra.launcher.ray.init.num_cpus: must be a whole number >= 1, got 0"),
])
def test_a_launcher_setting_that_would_fail_or_hang_is_one_line(capsys, launcher, expected):
    """joblib's n_jobs: 0 (a traceback, the parent left RUNNING) and Ray's num_cpus: 0 (no job ever
    starts) are refused before the sweep's parent run exists; good settings pass."""
    from omegaconf import OmegaConf

    from pipeline.tracking.callbacks import check_launcher

    with pytest.raises(SystemExit) as exc:
        check_launcher(OmegaConf.create({"hydra": {"launcher": launcher}}))
    assert exc.value.code == 1 and capsys.readouterr().err.strip() == expected
    check_launcher(OmegaConf.create({"hydra": {"launcher": {"n_jobs": -1, "ray": {"init": {"num_cpus": None}}}}}))


def test_slurm_without_a_cluster_is_one_line_before_the_parent_run(capsys, monkeypatch):
    """submitit's SLURM executor without sbatch: a traceback and the parent RUNNING, before; now one line."""
    import shutil

    from omegaconf import OmegaConf

    from helpers import compose
    from pipeline.tracking.callbacks import check_launcher

    cfg = compose(["hydra/launcher=slurm"], return_hydra_config=True)
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(SystemExit) as exc:
        check_launcher(cfg)
    assert exc.value.code == 1 and capsys.readouterr().err.startswith("error: hydra/launcher=slurm: sbatch is not")
    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/sbatch")
    check_launcher(cfg)
    assert OmegaConf.select(cfg, "hydra.launcher._target_").endswith("SlurmLauncher")


# -- paths: a store in any folder, a run folder of its own ------------------------------------------------
def test_a_store_under_a_folder_with_a_query_a_fragment_and_spaces_holds_the_run(tmp_path):
    """A ``?`` or ``#`` in a folder would start the SQLite URI's query or fragment: the URI is
    percent-encoded, the store lands where asked, and the printed ``mlflow ui`` command opens it."""
    import shlex

    from mlflow.tracking import MlflowClient

    from helpers import Runner
    from pipeline.record.links import ui_link
    from pipeline.tracking.store import db_path, ensure_experiment, resolve_uri

    root = tmp_path / "my runs?v=1#a"
    from pipeline.config.schema import TrackingSettings

    uri, artifacts = resolve_uri(TrackingSettings(root=str(root)), tmp_path)
    assert db_path(uri) == root / "mlflow.db" and "?" not in uri and "#" not in uri and " " not in uri
    ensure_experiment(uri, "ddtune", artifacts)
    doc, _ = Runner(root, tmp_path)(*QUICK)
    assert (root / "mlflow.db").is_file() and not (tmp_path / "my runs" / "mlflow.db").exists()
    assert MlflowClient(uri).get_run(doc["mlflow_run_id"]).info.status == "FINISHED"
    command = ui_link(uri, "1", doc["mlflow_run_id"]).split("  then")[0]
    assert shlex.split(command)[-1] == uri


@pytest.mark.parametrize("arg, said", [
    ("hydra.run.dir=''", "hydra.run.dir: the run's folder would be the launch folder"),
    ("hydra.run.dir=.", "hydra.run.dir: the run's folder would be the launch folder"),
    ("hydra.run.dir=done", "already holds a finished run (summary.json): a run never overwrites another's results"),
    ("hydra.sweep.dir=sweep", "hydra.sweep.dir: "),
])
def test_a_run_folder_that_holds_a_run_or_is_the_launch_folder_is_refused(tmp_path, arg, said):
    from pipeline.__main__ import refused_folder

    (tmp_path / "done").mkdir()
    (tmp_path / "done" / "summary.json").write_text("{}")
    (tmp_path / "sweep" / "0_seed=1").mkdir(parents=True)
    (tmp_path / "sweep" / "0_seed=1" / "summary.json").write_text("{}")
    line = refused_folder(["plant=g1", arg], tmp_path)
    assert line is not None and said in line, line
    assert refused_folder(["hydra.run.dir=new", "hydra.run.dir=outputs/${now:%H}"], tmp_path) is None


@pytest.mark.cli
def test_an_empty_run_folder_is_refused_before_hydra_writes_anything(tmp_path):
    res = cli("pipeline", *QUICK, "hydra.run.dir=''", cwd=tmp_path, timeout=120)
    assert res.returncode == 1 and res.stderr.strip().startswith("error: hydra.run.dir: the run's folder would be")
    assert not (tmp_path / ".hydra").exists() and not (tmp_path / "summary.json").exists()


def test_a_dataset_race_is_retried_and_a_dataset_that_fails_leaves_the_run_whole(run, monkeypatch, caplog):
    """Two jobs of a seed study log the same dataset at once: the loser's UNIQUE-constraint error is
    retried (it then finds the winner's row); a dataset that still fails is a warning, and the run is
    FINISHED with its artifacts (it was left RUNNING: a flaky kill -9 test showed it)."""
    from pipeline.tracking import tracker as tracker_module

    real = tracker_module.Tracker.log_dataset
    raised = []

    def racing(self, *args, **kwargs):
        original = self.client.log_inputs

        def once(*a, **k):
            if not raised:
                raised.append(1)
                raise RuntimeError("(sqlite3.IntegrityError) UNIQUE constraint failed: datasets.experiment_id, "
                                   "datasets.name, datasets.digest")
            return original(*a, **k)

        self.client.log_inputs = once
        try:
            return real(self, *args, **kwargs)
        finally:
            del self.client.log_inputs

    monkeypatch.setattr(tracker_module.Tracker, "log_dataset", racing)
    doc, _ = run(*QUICK)
    mlrun = run.mlflow_run(doc["mlflow_run_id"])
    assert raised and mlrun.info.status == "FINISHED" and len(mlrun.inputs.dataset_inputs) == 1

    def broken(self, *args, **kwargs):
        raise RuntimeError("the store refuses datasets")

    monkeypatch.setattr(tracker_module.Tracker, "log_dataset", broken)
    doc, out = run(*QUICK)
    mlrun = run.mlflow_run(doc["mlflow_run_id"])
    assert mlrun.info.status == "FINISHED" and not mlrun.inputs.dataset_inputs
    assert "the run's dataset was not logged (RuntimeError: the store refuses datasets)" in caplog.text
    from mlflow.tracking import MlflowClient

    from helpers import store_uri

    names = {a.path for a in MlflowClient(store_uri(run.store)).list_artifacts(doc["mlflow_run_id"])}
    assert "summary.json" in names


def test_artifacts_are_hard_links_that_mlflow_serves_and_old_symlinks_are_repaired(tmp_path):
    """Each artifact of the embedded store is the run folder's file under a second name (a hard link),
    listed and downloaded through MLflow (a symbolic link, before, was refused as "outside the
    artifact directory"); a store an older version filled with symbolic links
    gets hard links at the next launch, once."""
    from mlflow.tracking import MlflowClient

    from helpers import Runner, store_uri
    from pipeline.tracking.store import REPAIRED

    store = tmp_path / "store"
    run = Runner(store, tmp_path)
    doc, out = run(*QUICK)
    client = MlflowClient(store_uri(store))
    run_id = doc["mlflow_run_id"]
    art = Path(client.get_run(run_id).info.artifact_uri.removeprefix("file://"))
    summary = art / "summary.json"
    assert not summary.is_symlink() and summary.stat().st_ino == (out / "summary.json").stat().st_ino
    assert {a.path for a in client.list_artifacts(run_id)} >= {"summary.json", "experiment.csv", "controller.json"}
    got = client.download_artifacts(run_id, "summary.json", str(tmp_path / "down"))
    assert json.loads(Path(got).read_text())["params"] == doc["params"]
    # an older store: its artifacts symbolic links into the run folder
    summary.unlink()
    summary.symlink_to(out / "summary.json")
    (store / "mlartifacts" / REPAIRED).unlink()
    run(*QUICK)
    assert not summary.is_symlink() and json.loads(summary.read_text())["params"] == doc["params"]
    assert (store / "mlartifacts" / REPAIRED).exists()

"""Sweeps beyond one process: a Ray cluster (a head started here on 127.0.0.1) and submitit's local
executor (joblib's workers: tests/test_bad_input.py), all logging through one MLflow tracking server
(``ddtune-server`` on 127.0.0.1, the session's ``tracking_server``). Marked ``cluster``
(CI runs them; ``-m "not slow and not cluster"`` skips them)."""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
import signal
import subprocess
import sys
import time

import pytest

from helpers import check_sweep, children, cli, free_port, wait_for

pytestmark = [pytest.mark.cluster, pytest.mark.cli]
#: Every test of the session's tracking server runs on one xdist worker (one server, one Ray head).
ON_RAY = pytest.mark.xdist_group("server")
# (installed, not imported: the launches run in their own processes, and Ray's import is 0.3 s of each
# worker's collection)
for _name in ("ray", "hydra_plugins.hydra_submitit_launcher"):
    if importlib.util.find_spec(_name) is None:
        pytest.skip(f"{_name} is not installed (the ray and slurm extras)", allow_module_level=True)

#: An 8-job seed study, as small as a VRFT job gets (more jobs than workers: Ray reuses them).
SWEEP = ("-m", "plant=g1", "method=vrft", "data.duration=5", "plots=false", "seed=range(8)")


@pytest.fixture(scope="module")
def ray_env(tmp_path_factory):
    """A Ray head on 127.0.0.1 (token authentication, no dashboard, no usage stats), killed after
    the module: the environment that joins it."""
    temp = tmp_path_factory.mktemp("ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
           "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    head = subprocess.Popen(["ray", "start", "--head", "--block", "--node-ip-address=127.0.0.1", "--port=0",
                             "--include-dashboard=false", "--num-cpus=2", "--disable-usage-stats",
                             f"--temp-dir={temp}"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    address_file = temp / "ray_current_cluster"
    try:
        assert wait_for(lambda: address_file.exists() or head.poll() is not None, 120) and address_file.exists(), \
            "the Ray head did not start"
        yield {**env, "RAY_ADDRESS": address_file.read_text().strip()}
    finally:
        os.killpg(head.pid, signal.SIGKILL)  # (its whole process group: raylet, GCS, agents)
        head.wait(timeout=30)


@pytest.fixture
def server(tracking_server):
    return tracking_server


@ON_RAY
def test_a_sweep_on_a_ray_cluster_logs_through_the_server(tmp_path, server, ray_env):
    res = cli("pipeline", *SWEEP, "hydra/launcher=ray_cluster", cwd=tmp_path,
              env={**ray_env, "MLFLOW_TRACKING_URI": server}, timeout=600)
    check_sweep(res, tmp_path, server)
    assert "embedded store" not in res.stderr  # (a server: no warning)


@ON_RAY
@pytest.mark.slow
def test_the_same_sweep_through_submitit_local(tmp_path, server):
    """(2 of the 16 jobs: each is a Python process of its own, as SLURM starts them; the slow suite, for
    the default suite's time.)"""
    res = cli("pipeline", *SWEEP[:-1], "seed=range(2)", "hydra/launcher=submitit_local", cwd=tmp_path,
              env={"MLFLOW_TRACKING_URI": server}, timeout=600)
    check_sweep(res, tmp_path, server, jobs=2)


@ON_RAY
@pytest.mark.slow
def test_a_worker_killed_mid_job_fails_that_job_alone(tmp_path, server, ray_env):
    """SIGKILL of one job's Ray worker: that job is reported killed (summary and MLflow run), its
    sibling finishes, the parent closes as FAILED and the sweep exits 1 (the slow suite: two long
    jobs on Ray, for the default suite's time)."""
    from mlflow.tracking import MlflowClient

    env = {**ray_env, "MLFLOW_TRACKING_URI": server}
    full = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | env
    sweep = subprocess.Popen([sys.executable, "-m", "pipeline", "-m", "plant=g1", "method=vtiger", "data.duration=60",
                              "optimiser.iters=1200", "plots=false", "seed=0,1", "hydra/launcher=ray_cluster"],
                             cwd=tmp_path, env=full, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = MlflowClient(server)
    victim = None
    deadline = time.monotonic() + 180
    while victim is None and time.monotonic() < deadline and sweep.poll() is None:
        exp = client.get_experiment_by_name("ddtune")
        running = client.search_runs([exp.experiment_id], filter_string="attributes.status = 'RUNNING' and "
                                     "tags.`job.output_dir` LIKE '%0_seed=0'") if exp else []
        if running and "ddtune.pid" in running[0].data.tags:
            victim = running[0]
        time.sleep(0.2)
    assert victim is not None, "job 0 never started"
    os.kill(int(victim.data.tags["ddtune.pid"]), signal.SIGKILL)
    out, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 1, err[-3000:]
    assert "its Ray worker was lost" in err and "1 job(s) of the sweep failed" in err
    docs = {p.parent.name: json.loads(p.read_text()) for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json")}
    assert sorted(d["status"] for d in docs.values()) == ["killed", "ok"], docs
    assert client.get_run(victim.info.run_id).info.status == "KILLED"
    parent = client.get_run(victim.data.tags["mlflow.parentRunId"])
    assert parent.info.status == "FAILED"
    _, runs = children(server, parent.info.run_id)
    assert sorted(r.info.status for r in runs) == ["FINISHED", "KILLED"]


def test_a_cluster_address_that_nothing_answers_is_known_before_ray_waits():
    """The check before Ray is joined (Ray itself retries for minutes): a host:port where nothing
    listens is unreachable; ``auto`` and ``ray://`` addresses are Ray's to resolve."""
    import socket

    from pipeline.tracking.launchers import reachable

    closed = free_port()
    assert reachable(f"127.0.0.1:{closed}", timeout=1.0) is False
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen(1)
        assert reachable(f"127.0.0.1:{sock.getsockname()[1]}", timeout=1.0) is True
    assert reachable("auto") is None and reachable("ray://head:10001") is None


@ON_RAY
@pytest.mark.slow  # (a CLI sweep; the address check above runs in the default suite)
def test_a_cluster_that_does_not_answer_is_one_line(tmp_path):
    res = cli("pipeline", *SWEEP[:-1], "seed=0,1", "hydra/launcher=ray_cluster", cwd=tmp_path,
              env={"RAY_ADDRESS": f"127.0.0.1:{free_port()}"}, timeout=120)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines()[-1].startswith("error: hydra/launcher.ray.init.address: nothing answers at")
    assert "Traceback" not in res.stderr


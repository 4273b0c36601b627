"""Shared test helpers: compose the real configs, run the real pipeline in-process or as a CLI, and
the ideal cases several test modules build on."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"


def compose(overrides=(), return_hydra_config=False):
    """The config ``python -m pipeline <overrides>`` composes."""
    from pipeline.config.context import compose_config

    return compose_config(overrides, return_hydra_config=return_hydra_config)


class Runner:
    """Runs the pipeline's task function in this process, as Hydra would for one job."""

    def __init__(self, store: Path, tmp_path: Path, pin: bool = True):
        self.store = store
        self.tmp_path = tmp_path
        self.count = 0
        self.pin = pin

    #: Groups the spine tests pin unless a test chooses them (the app's default is the USM Case 1).
    PINNED = ("plant=g1", "method=vrft")

    def __call__(self, *overrides: str, expect_fail: bool = False, out_dir: Path | None = None):
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
        from omegaconf import OmegaConf, open_dict

        from pipeline.job import run_job

        self.count += 1
        out_dir = out_dir or self.tmp_path / f"job{self.count}"
        pinned = [p for p in self.PINNED if self.pin and not any(o.startswith(p.split("=")[0] + "=") for o in overrides)]
        # (figures cost a third of a small run: the tests that look at them ask for plots=true)
        quiet = [] if any(o.startswith("plots=") for o in overrides) else ["plots=false"]
        cfg = compose([*pinned, *quiet, *overrides, f"tracking.root='{self.store}'"], return_hydra_config=True)
        with open_dict(cfg):
            cfg.hydra.runtime.output_dir = str(out_dir)
            cfg.hydra.runtime.cwd = str(self.tmp_path)
            cfg.hydra.mode = RunMode.RUN
        HydraConfig.instance().set_config(cfg)
        task = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
        env_uri = os.environ.pop("MLFLOW_TRACKING_URI", None)
        try:
            if expect_fail:
                with pytest.raises(SystemExit) as exc:
                    run_job(task)
                assert exc.value.code == 1
            else:
                run_job(task)
        finally:
            if env_uri is not None:
                os.environ["MLFLOW_TRACKING_URI"] = env_uri
        summary = out_dir / "summary.json"
        doc = json.loads(summary.read_text()) if summary.exists() else None
        return doc, out_dir

    def mlflow_run(self, run_id: str):
        from mlflow.tracking import MlflowClient

        return MlflowClient(store_uri(self.store)).get_run(run_id)


def entry_point(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """``python -m pipeline <args>`` through its entry point (``pipeline.__main__.run``) in this
    process, for a command that ends before any job runs (``--help``, a composition error):
    (exit code, stdout, stderr)."""
    from hydra.core.global_hydra import GlobalHydra

    from pipeline.__main__ import run

    monkeypatch.setattr("sys.argv", ["pipeline", *args])
    capsys.readouterr()
    try:
        with pytest.raises(SystemExit) as exc:
            run()
    finally:
        GlobalHydra.instance().clear()
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def store_uri(root: Path) -> str:
    """The tracking URI of the embedded store under ``root``."""
    from pipeline.config.schema import TrackingSettings
    from pipeline.tracking.store import resolve_uri

    return resolve_uri(TrackingSettings(root=str(root)), root)[0]


def as_typed(argv: list[str]) -> list[str]:
    """The command as a user's shell runs it: ``python`` is this interpreter, a console script the
    one installed beside it."""
    if argv[0] == "python":
        return [sys.executable, *argv[1:]]
    script = Path(sys.executable).parent / argv[0]
    return [str(script) if script.exists() else shutil.which(argv[0]) or argv[0], *argv[1:]]


def cli_env(env: dict | None = None) -> dict:
    """The environment of a launch: this one's, without MLFLOW_TRACKING_URI unless ``env`` gives it."""
    full_env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    full_env.update(env or {})
    return full_env


def cli(*args: str, cwd: Path, env: dict | None = None, timeout: float = 300,
        fresh: bool = False) -> subprocess.CompletedProcess:
    """``python -m pipeline ...`` as a user types it, in a process of its own: forked from the
    session's warm interpreter (:mod:`forked`), or with ``fresh`` a new interpreter."""
    if fresh:
        return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=cli_env(env), capture_output=True,
                              text=True, timeout=timeout)
    import forked

    return forked.run(args[0], *args[1:], cwd=cwd, env=cli_env(env), timeout=timeout)


def ideal_usm_case(theta_star=(40.0, 0.05, 150.0)):
    """Ideal USM (dead zone 30° + linear G), and M = G C*/(1 + G C*) for a velocity PID C*."""
    from methods.core.analysis import characteristic_polynomial
    from methods.core.controllers import pid
    from methods.core.experiment import Experiment
    from methods.core.transfer import DiscreteTF, discretise
    from pipeline.stages.loop import closed_loop
    from plants.usm import UltrasonicMotor

    ts = 1e-3
    plant = UltrasonicMotor(load=True, ideal=True, dead_zone_pos=20.0, dead_zone_neg=20.0, input_quantum=None)
    g = discretise(np.array([plant.speed_gain * plant.load_speed_gain]), np.array([plant.time_constant, 1.0, 0.0]),
                   ts, "zoh")
    c = pid(ts, form="velocity", bounds={"lb": [0, 0, 0], "ub": [400, 4, 2000]})
    cs = c.tf(theta_star)
    m = DiscreteTF(np.convolve(g.b, cs.b), characteristic_polynomial(g, cs), ts)
    t = np.arange(2000) * ts
    r = 15 * np.sin(2 * np.pi * t / 2)
    d0 = closed_loop(plant, c.tf([4.0, 0.1, 1.0]), r, seed=0)
    exp = Experiment(ts=ts, t=t, r=r, u=d0.u, y=d0.y)
    return plant, g, c, m, exp


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_for(predicate, timeout: float = 60.0, every: float = 0.1) -> bool:
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every)
    return False


# -- sweeps logged to a tracking server (tests/test_cluster.py, tests/test_browser.py) ----------------
def children(uri: str, parent: str):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    exp = client.get_run(parent).info.experiment_id
    return client, client.search_runs([exp], filter_string=f"tags.mlflow.parentRunId = '{parent}'", max_results=1000)


def parent_of(uri: str, sweep_dir: Path):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("ddtune")
    runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`sweep.dir` = '{sweep_dir.resolve()}' and "
                                                                 "tags.`sweep.overrides` != ''")
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    assert len(parents) == 1, [r.info.run_name for r in runs]
    return parents[0]


def check_sweep(res: subprocess.CompletedProcess, cwd: Path, uri: str, jobs: int = 8) -> None:
    """Every job FINISHED under one FINISHED parent, its summary in the sweep folder, its artifacts
    readable through the server, and the sweep's table printed."""
    import mlflow

    assert res.returncode == 0, res.stderr[-3000:]
    (sweep_dir,) = list(cwd.glob("outputs/multirun/*/*"))
    docs = {p.parent.name: json.loads(p.read_text()) for p in sweep_dir.glob("*/summary.json")}
    assert len(docs) == jobs and all(d["status"] == "ok" for d in docs.values())
    parent = parent_of(uri, sweep_dir)
    assert parent.info.status == "FINISHED"
    client, runs = children(uri, parent.info.run_id)
    assert len(runs) == jobs and {r.info.status for r in runs} == {"FINISHED"}
    assert {r.data.tags["job.output_dir"] for r in runs} == {str(sweep_dir / name) for name in docs}
    one = runs[0]
    local = docs[Path(one.data.tags["job.output_dir"]).name]
    path = mlflow.artifacts.download_artifacts(run_id=one.info.run_id, artifact_path="summary.json", tracking_uri=uri,
                                               dst_path=str(cwd / "downloaded"))
    assert json.loads(Path(path).read_text())["params"] == local["params"]
    assert (sweep_dir / "summary.md").read_text().count("| ok |") == jobs
    assert res.stdout.count("| ok |") == jobs
    # the sweep's last lines: the count per verdict, where its table is, and the link to its jobs, best first
    import re

    counts = re.search(rf"^{jobs} job\(s\): (.*); the table in (.*)/summary.md and summary.csv$", res.stdout, re.M)
    assert counts and sum(int(n.split()[0]) for n in counts.group(1).split(", ")) == jobs, res.stdout[-2000:]
    assert (cwd / counts.group(2)).resolve() == sweep_dir.resolve()
    (link,) = [line for line in res.stdout.splitlines() if line.startswith("MLflow sweep: ")]
    assert f"searchFilter=tags.mlflow.parentRunId%20%3D%20%27{parent.info.run_id}%27" in link
    assert "orderByKey=metrics.%60J%60&orderByAsc=true" in link





def artifact_paths(client, run_id: str, path: str | None = None) -> list[str]:
    """Every artifact file of a run (its folders walked)."""
    out = []
    for item in client.list_artifacts(run_id, path):
        out += artifact_paths(client, run_id, item.path) if item.is_dir else [item.path]
    return out


def fetch_artifact(url: str, run_id: str, path: str) -> bytes:
    """An artifact as the MLflow UI fetches it (the server's get-artifact endpoint): its bytes, HTTP 200."""
    import urllib.parse
    import urllib.request

    query = urllib.parse.urlencode({"path": path, "run_uuid": run_id})
    with urllib.request.urlopen(f"{url}/get-artifact?{query}", timeout=30) as reply:
        assert reply.status == 200, (path, reply.status)
        return reply.read()


def check_artifact(path: str, body: bytes) -> None:
    """A PNG decodes, a JSON parses."""
    import io

    if path.endswith(".png"):
        import matplotlib.image

        assert matplotlib.image.imread(io.BytesIO(body), format="png").size > 0, path
    elif path.endswith(".json"):
        json.loads(body)

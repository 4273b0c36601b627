"""The launchers' benchmark of :mod:`pipeline.tools.bench` (``ddtune-bench --only launchers``): a VRFT
seed study per launcher, its wall time against the summed compute of its jobs, and its CPU per job
against a hand-written loop of the same jobs (:func:`pipeline.tools.handwritten.loop`).

The loop runs each job's experiment, VRFT, validation, files and MLflow run, and no data-based
prediction. So each targeted launcher runs the study twice: as a user types it (the prediction on,
the default) and with ``validate.predictor=none``, the loop's work; the prediction's own cost is the
prediction benchmark's figure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

#: The launchers of the seed study, each on 2 workers.
LAUNCHERS = {
    "joblib": ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"],
    "ray (private)": ["hydra/launcher=ray", "hydra.launcher.ray.init.num_cpus=2"],
    "submitit_local": ["hydra/launcher=submitit_local", "hydra.sweeper.max_batch_size=2"],
}

#: The launchers the per-job target (≤ 0.3 s of CPU beyond the loop's) is set for.
TARGETED = ("joblib", "ray (private)")

#: The study's variants: as typed, and the loop's work (no prediction).
VARIANTS = (("", []), (", without the prediction (the loop's work)", ["validate.predictor=none"]))


def launcher_overhead(jobs: int = 200, workers: int = 2, only: Sequence[str] | None = None
                      ) -> list[tuple[str, str, str]]:
    """A VRFT seed study per launcher (``only``: these of :data:`LAUNCHERS`): its wall time against
    the summed compute of its jobs, and its CPU per job against the hand-written loop's per run
    (:func:`pipeline.tools.handwritten.loop`: the same jobs one after another in one process, each
    its own experiment, VRFT, validation, files and MLflow run; the loop's imports counted too, as
    the sweep's launcher's and workers' are). CPU is the machine's while each runs: run it on a
    quiet machine."""
    rows = []
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("MLFLOW_TRACKING_URI", None)
    with tempfile.TemporaryDirectory() as tmp:
        before = machine_cpu()
        subprocess.run([sys.executable, "-m", "pipeline.tools.handwritten", "--loop", str(jobs), tmp], check=True,
                       capture_output=True)
        loop_cpu = (machine_cpu() - before) / jobs
    rows.append((f"hand-written loop of the {jobs} jobs in one process (no prediction), CPU", f"{loop_cpu:.2f} s/run",
                 ""))
    for name, extra in LAUNCHERS.items():
        if only and name.split(" ")[0] not in only:
            continue
        for label, variant in VARIANTS if name in TARGETED else VARIANTS[:1]:
            rows += _study(name + label, [*extra, *variant], jobs, workers, loop_cpu, env,
                           "≤ 0.3 s/job" if name in TARGETED else "")
    return rows


def _study(name: str, extra: list[str], jobs: int, workers: int, loop_cpu: float, env: dict,
           target: str) -> list[tuple[str, str, str]]:
    """The rows of one seed study: wall time and overhead, and CPU per job beyond the loop's."""
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        cmd = [sys.executable, "-m", "pipeline", "-m", "plant=g1", "method=vrft", "data.duration=5",
               "plots=false", f"seed=range({jobs})", *extra]
        before = machine_cpu()
        t0 = time.perf_counter()
        res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        cpu = (machine_cpu() - before) / jobs  # (the launcher, its workers, Ray's daemons)
        docs = [json.loads(p.read_text()) for p in cwd.glob("outputs/multirun/*/*/*/summary.json")]
    if res.returncode != 0 or len(docs) != jobs:
        return [(f"{jobs}-job seed study, {name}", f"failed ({len(docs)} summaries): "
                 f"{(res.stderr.strip().splitlines() or [''])[-1][:200]}", "")]
    compute = sum(d["metrics"]["total_time_s"] for d in docs)
    overhead = (wall * workers - compute) / jobs
    return [(f"{jobs}-job VRFT seed study, {name} ({workers} workers)",
             f"{wall:.1f} s, {jobs / wall:.1f} jobs/s; compute {compute:.1f} s; overhead "
             f"{overhead:.2f} s/job; wall / (compute / {workers}) = {wall * workers / compute:.1f}×", ""),
            (f"{jobs}-job VRFT seed study, {name}: CPU per job beyond the hand-written loop's per run",
             f"{cpu - loop_cpu:.2f} s/job ({cpu:.2f} s/job against {loop_cpu:.2f} s/run)", target)]


def machine_cpu() -> float:
    """Busy CPU seconds of the whole machine (Linux's /proc/stat), else of this process's children
    that have been waited for. A sweep's processes are not all this process's descendants that it
    waits for (Ray's workers are the raylet's), so the launchers' figures take the machine's: they
    are right on a quiet machine."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return children_cpu()
    user, nice, system, _idle, _iowait, irq, softirq, _steal = v  # (a hypervisor's steal is no one's work here)
    return (user + nice + system + irq + softirq) / os.sysconf("SC_CLK_TCK")


def children_cpu() -> float:
    """CPU seconds (user + system) of this process's children that have been waited for."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime

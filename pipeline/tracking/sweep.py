"""A sweep's outcome, wherever its jobs ran: the swept axes, every job's result (its ``summary.json``
in the sweep folder, or, for jobs that ran on another machine, its MLflow run under the sweep's
parent run), the jobs that failed, and the closing table (saved as ``summary.md`` / ``summary.csv``)."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pipeline.record.console import markdown_table
from pipeline.tracking.store import client, search_all

log = logging.getLogger(__name__)

#: Columns of a sweep's table besides the swept keys.
TABLE_METRICS = ("J", "J0", "overshoot_pct", "settling_time_s", "gain_margin_db", "phase_margin_deg")


@dataclass(frozen=True)
class JobOutcome:
    """One job of a sweep: its folder's name, its overrides and its summary (None: unreadable)."""

    name: str
    overrides: list[str]
    doc: dict[str, Any] | None
    where: str = ""
    source: str = field(default="summary.json")


def sweep_size(axes: dict[str, list[str]]) -> int:
    size = 1
    for values in axes.values():
        size *= len(values)
    return size


def local_jobs(sweep_dir: Path) -> list[JobOutcome]:
    """The jobs whose ``summary.json`` is in the sweep folder."""
    out = []
    for path in sorted(sweep_dir.glob("**/summary.json")):
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            doc = None
        overrides = path.parent / ".hydra" / "overrides.yaml"
        items = [str(o) for o in yaml.safe_load(overrides.read_text()) or []] if overrides.exists() else []
        out.append(JobOutcome(path.parent.name, items, doc, str(path.parent)))
    return out


def tracked_jobs(uri: str, parent: str, close_running: bool = True) -> list[JobOutcome]:
    """The jobs of the sweep's parent run, read back from the tracking store (paged). A job still
    RUNNING when its sweep has ended lost its process (a worker killed, a node gone): closed as KILLED."""
    store = client(uri)
    parent_run = store.get_run(parent)
    out = []
    for run in search_all(store, [parent_run.info.experiment_id], f"tags.mlflow.parentRunId = '{parent}'"):
        tags, status = run.data.tags, run.info.status
        if status == "RUNNING" and close_running:
            store.set_tag(run.info.run_id, "ddtune.closed", "still running when its sweep ended: its worker was lost")
            store.set_terminated(run.info.run_id, status="KILLED")
            status = "KILLED"
        metrics = dict(run.data.metrics)
        doc = {"status": tags.get("status") if status != "KILLED" else "killed",
               "error": tags.get("error") or (None if status == "FINISHED" else f"MLflow run {status}"),
               "verdict": tags.get("verdict"),
               "metrics": {k: v for k, v in metrics.items() if not k.startswith("gain.")},
               "params": {k[len("gain."):]: v for k, v in metrics.items() if k.startswith("gain.")},
               "mlflow_run_id": run.info.run_id, "method": tags.get("choice.method"), "plant": tags.get("choice.plant")}
        if doc["status"] is None:
            doc["status"] = "ok" if status == "FINISHED" else "failed"
        folder = tags.get("job.output_dir", "")
        out.append(JobOutcome(Path(folder).name or run.info.run_id, json.loads(tags.get("job.overrides") or "[]"), doc,
                              folder, source=f"MLflow run {run.info.run_id}"))
    return out


def sweep_jobs(sweep_dir: Path, uri: str | None = None, parent: str | None = None,
               expected: int | None = None) -> list[JobOutcome]:
    """Every job of the sweep: from the sweep folder, completed by the tracking store for the jobs
    whose folder is not on this machine (or whose run was still RUNNING: then closed as KILLED)."""
    jobs = {j.name: j for j in local_jobs(sweep_dir)}
    if uri and parent:
        try:
            for job in tracked_jobs(uri, parent):
                if job.name not in jobs:
                    jobs[job.name] = job
        except Exception as err:  # noqa: BLE001 - the local summaries stand on their own
            log.warning("the sweep's runs could not be read back from %s: %s", uri, err)
    out = sorted(jobs.values(), key=_job_number)
    if expected and len(out) < expected:
        log.warning("%d of the sweep's %d jobs left no result (their worker was lost before they began)",
                    expected - len(out), expected)
    return out


def _job_number(job: JobOutcome) -> int:
    head = job.name.split("_")[0]
    return int(head) if head.isdigit() else 1 << 30


def sweep_failures(jobs: Iterable[JobOutcome], fail_on: set[str] = frozenset(),
                   expected: int | None = None) -> list[tuple[str, str]]:
    """(job, error) of every job whose result says failed or killed, whose verdict is in ``fail_on``,
    and one line for the jobs that left no result at all."""
    jobs = list(jobs)
    out = []
    for job in jobs:
        doc, where = job.doc, job.where or job.name
        if doc is None:
            out.append((where, "unreadable summary.json"))
        elif doc.get("status") != "ok":
            out.append((where, str(doc.get("error"))))
        elif doc.get("verdict") in fail_on:
            out.append((where, f"verdict {doc['verdict']}: {'; '.join(doc.get('reasons') or [])}"))
    if expected and len(jobs) < expected:
        out.append(("sweep", f"{expected - len(jobs)} job(s) left no result (a worker lost before they began)"))
    return out


def sweep_table(jobs: Iterable[JobOutcome], keys: list[str], sweep_dir: Path | None = None) -> str:
    """The sweep's table, one row per job: saved as summary.md and summary.csv in ``sweep_dir``,
    returned as markdown."""
    import pandas as pd

    rows = []
    for job in jobs:
        if job.doc is None:
            continue
        chosen = {}
        for line in job.overrides:
            k, _, v = line.partition("=")
            if not keys or k in keys:
                chosen[k] = v
        row = {"job": job.name, **chosen, "status": job.doc.get("status"), "verdict": job.doc.get("verdict")}
        metrics = job.doc.get("metrics") or {}
        row.update({k: metrics.get(k) for k in TABLE_METRICS if k in metrics})
        row.update(job.doc.get("params") or {})
        rows.append(row)
    if not rows:
        return ""
    df = pd.DataFrame(rows)
    text = markdown_table(df)
    if sweep_dir is not None:
        df.to_csv(sweep_dir / "summary.csv", index=False)
        (sweep_dir / "summary.md").write_text(text + "\n")
    return text

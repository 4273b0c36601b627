"""A sweep's outcome, wherever its jobs ran: the swept axes, every job's result (its ``summary.json``
in the sweep folder, or, for jobs that ran on another machine, its MLflow run under the sweep's
parent run), the jobs that failed, and the closing table (saved as ``summary.md`` / ``summary.csv``)."""

from __future__ import annotations

import json
import logging
import math
from collections import Counter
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
#: A multivariable job's own columns (pipeline.stages.mimo): the loops' J, the coupling and the robustness figure.
MIMO_METRICS = ("J_1", "J_2", "J_3", "coupling", "min_sv_i_plus_l")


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
        row.update({k: metrics.get(k) for k in (*TABLE_METRICS, *MIMO_METRICS) if k in metrics})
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


def figure(job: JobOutcome, metric: str) -> float | None:
    """The job's ``metric`` where it is a finite number, else None."""
    value = ((job.doc or {}).get("metrics") or {}).get(metric)
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def ranked(job: JobOutcome) -> bool:
    """A finished job whose figures describe a loop that settles (an unstable one's J is meaningless)."""
    return job.doc is not None and job.doc.get("status") == "ok" and job.doc.get("verdict") != "unstable"


def rank_metric(jobs: Iterable[JobOutcome]) -> str | None:
    """The figure a sweep's jobs are ranked on: ``J`` (against the reference model) where every
    ranked job has it, else ``J_track`` (Σ(y − r)², which every method has: V-Tiger's sweeps); None
    when no job can be ranked."""
    shown = [j for j in jobs if ranked(j)]
    for metric in ("J", "J_track"):
        if shown and all(figure(j, metric) is not None for j in shown):
            return metric
    return None


#: The figure of the initial loop beside each ranking figure.
INITIAL = {"J": "J0", "J_track": "J0_track"}


@dataclass(frozen=True)
class Winner:
    """The best contender of one group of a sweep's jobs.

    Attributes
    ----------
    group : str
        The group's values of the swept keys other than ``method`` and ``seed`` (``case=case3``),
        or ``all jobs``.
    label : str
        The winning method (with ``method`` swept: the lowest mean over the group's seeds), else the
        group's own method.
    value, initial : float or None
        Its figure (``metric``) and the initial loop's (``J0``/``J0_track``), means over its jobs.
    job : JobOutcome
        Its best job (the one to open).
    scores : dict
        Every method of the group and its mean ``metric``, lowest first.
    jobs : int
        The winner's jobs in the group (its seeds).
    """

    group: str
    label: str
    value: float
    initial: float | None
    job: JobOutcome
    scores: dict[str, float] = field(default_factory=dict)
    jobs: int = 1


def _values(job: JobOutcome) -> dict[str, str]:
    pairs = (o.split("=", 1) for o in job.overrides if "=" in o)
    return {k.lstrip("+~"): v for k, v in pairs}


def _mean(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def winners(jobs: Iterable[JobOutcome], axes: Iterable[str], metric: str) -> list[Winner]:
    """The winner of each group (per case for Table 1, per plant for the V-Tiger presets): the
    method with the lowest mean ``metric`` over the group's finished, non-diverging jobs, in the
    sweep's order (a group of one method: that method, beside its initial loop)."""
    axes = list(axes)
    keys = [k for k in axes if k not in ("method", "seed")]
    groups: dict[str, dict[str, list[JobOutcome]]] = {}
    for job in jobs:
        if not ranked(job) or figure(job, metric) is None:
            continue
        values = _values(job)
        group = ",".join(f"{k}={values.get(k)}" for k in keys) or "all jobs"
        method = values.get("method") or str((job.doc or {}).get("method"))
        groups.setdefault(group, {}).setdefault(method, []).append(job)
    out = []
    for group, contenders in groups.items():
        scores = {m: _mean([figure(j, metric) for j in js]) or 0.0 for m, js in contenders.items()}
        best = min(scores, key=lambda m: scores[m])
        job = min(contenders[best], key=lambda j: figure(j, metric) or math.inf)
        initial = _mean([figure(j, INITIAL[metric]) for j in contenders[best]])
        ordered = dict(sorted(scores.items(), key=lambda kv: kv[1]))
        out.append(Winner(group, best, scores[best], initial, job, ordered, len(contenders[best])))
    return out


def best_job(jobs: Iterable[JobOutcome], metric: str) -> JobOutcome | None:
    """The finished, non-diverging job with the lowest ``metric``."""
    shown = [j for j in jobs if ranked(j) and figure(j, metric) is not None]
    return min(shown, key=lambda j: figure(j, metric) or 0.0) if shown else None


def verdict_counts(jobs: Iterable[JobOutcome]) -> dict[str, int]:
    """How many jobs got each verdict (``failed``/``killed`` for those that did not complete)."""
    counts: Counter[str] = Counter()
    for job in jobs:
        doc = job.doc or {"status": "unreadable"}
        counts[str(doc.get("verdict") if doc.get("status") == "ok" else doc.get("status"))] += 1
    return dict(counts)


@dataclass(frozen=True)
class Outcome:
    """What a sweep's jobs add up to: the figure they are ranked on (None: no job can be ranked),
    the winner of each group, the best job and the count per verdict."""

    metric: str | None
    winners: list[Winner]
    best: JobOutcome | None
    verdicts: dict[str, int]


def outcome(jobs: list[JobOutcome], axes: Iterable[str]) -> Outcome:
    """The sweep's :class:`Outcome` over its swept keys ``axes``."""
    metric = rank_metric(jobs)
    return Outcome(metric, winners(jobs, axes, metric) if metric else [], best_job(jobs, metric) if metric else None,
                   verdict_counts(jobs))


def write_outcome(sweep_dir: Path, jobs: list[JobOutcome], axes: dict[str, list[str]], result: Outcome,
                  draw: bool = True) -> None:
    """``sweep.json`` (the figure the jobs are ranked on, the winner of each group with every
    method's score, the best job, the count per verdict) and, with ``draw``, ``sweep.png`` (every
    job's figure, lowest first) in the sweep folder."""
    from pipeline.record.artifacts import write_json

    metric = result.metric

    def job_ref(job: JobOutcome) -> dict[str, Any]:  # (called only when the jobs are ranked on a metric)
        return {"job": job.name, "mlflow_run_id": (job.doc or {}).get("mlflow_run_id"),
                str(metric): figure(job, str(metric))}

    write_json(sweep_dir / "sweep.json", {
        "ranked_on": metric, "axes": axes, "verdicts": result.verdicts,
        "winners": [{"group": w.group, "method": w.label, str(metric): w.value, "initial": w.initial,
                     "scores": w.scores, **job_ref(w.job)} for w in result.winners],
        "best": job_ref(result.best) if result.best else None})
    if draw and metric:
        from pipeline.record.plots import plot_sweep

        rows = [(j.name, v, str((j.doc or {}).get("verdict"))) for j in jobs if ranked(j)
                and (v := figure(j, metric)) is not None]
        plot_sweep(sweep_dir / "sweep.png", rows, metric)

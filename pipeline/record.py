"""The record stage: every artifact of a run and its MLflow run.

``summary.json`` is written first (so a finished result is never lost), then the data
(``experiment.csv``, ``validation.csv``), the tuned controller (``controller.json``) and the
figures; then the MLflow run gets the params, metrics, step metrics, status and artifacts.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

if TYPE_CHECKING:
    from pipeline.run import JobState
    from pipeline.tracking import Tracker

log = logging.getLogger("pipeline")

SUMMARY = "summary.json"


def _clean(v: Any) -> Any:
    """numpy scalars → Python floats; non-finite floats → None (JSON has no NaN)."""
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def summary(status: str, error: str | None, choices: Mapping[str, str], seed: int,
            params: Mapping[str, float] | None = None, initial_params: Mapping[str, float] | None = None,
            metrics: Mapping[str, float] | None = None, mlflow_run_id: str | None = None,
            notes: list[str] | None = None, verdict: str | None = None,
            reasons: list[str] | None = None) -> dict[str, Any]:
    """The ``summary.json`` document; metrics that are not finite are dropped."""
    metrics = {k: float(v) for k, v in (metrics or {}).items() if v is not None and math.isfinite(float(v))}
    return _clean({
        "status": status, "error": error, "verdict": verdict, "reasons": list(reasons or []),
        "plant": choices.get("plant"), "method": choices.get("method"), "data": choices.get("data"),
        "controller": choices.get("controller"), "optimiser": choices.get("optimiser"), "seed": int(seed),
        "params": dict(params or {}), "initial_params": None if initial_params is None else dict(initial_params),
        "metrics": metrics, "mlflow_run_id": mlflow_run_id, "notes": list(notes or []),
    })


def write_json(path: Path, doc: Mapping[str, Any]) -> Path:
    """Write atomically (a temporary file renamed over ``path``); on failure (a full disk) no
    temporary file is left behind."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        tmp.write_text(json.dumps(_clean(doc), indent=2, sort_keys=False) + "\n")
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_csv(path: Path, columns: Mapping[str, np.ndarray], digits: int = 17) -> Path:
    """A CSV with ``digits`` significant digits (17: the data read back exactly, as recorded data)."""
    import pandas as pd

    pd.DataFrame({k: np.asarray(v) for k, v in columns.items()}).to_csv(path, index=False,
                                                                         float_format=f"%.{digits}g")
    return path


def write_outputs(out_dir: Path, job: "JobState", doc: Mapping[str, Any], error: str | None,
                  figures: bool = True, minimal: bool = False) -> list[Path]:
    """summary.json first (so a finished result is never lost), then data, controller and (unless
    ``figures`` is false: ``plots=false``) the figures; ``minimal`` (``artifacts=minimal``): the
    summary and the controller only."""
    from pipeline import plots
    from pipeline.compose import one_line
    from pipeline.recorded import sidecar, sidecar_path, to_frame

    out_dir.mkdir(parents=True, exist_ok=True)
    files = [write_json(out_dir / SUMMARY, doc)]
    try:
        exp = job.raw
        if exp is not None and not minimal:
            files.append(write_csv(out_dir / "experiment.csv", to_frame(exp)))
            files.append(write_json(sidecar_path(out_dir / "experiment.csv"),
                                    sidecar(exp, doc.get("initial_params"), doc.get("controller"))))
        result = job.result
        if result is not None and not error:
            files.append(write_json(out_dir / "controller.json", result.to_dict()))
            if result.trace is not None and not minimal:
                files.append(write_csv(out_dir / "gains.csv", {"t": exp.t, **{
                    n: result.trace.gains[:, i] for i, n in enumerate(result.names)}}, digits=10))
        val = job.validation
        if val is not None and val.loop is not None and not error and not minimal:
            cols = {"t": exp.t, "r": val.loop.r, "u": val.loop.u, "y": val.loop.y}
            if val.loop.y_true is not None and np.any(val.loop.y_true != val.loop.y):
                cols["y_true"] = val.loop.y_true
            if val.y_model is not None:
                cols["y_model"] = val.y_model
            if val.y_virtual is not None:
                cols["y_virtual"] = val.y_virtual
            files.append(write_csv(out_dir / "validation.csv", cols, digits=10))  # (for plots, not re-tuning)
        if figures:
            files.extend(plots.figures(out_dir, job, doc))
    except Exception as err:  # noqa: BLE001 - artifacts are extras; the summary is already safe
        log.warning("could not write all artifacts: %s", one_line(err))
    return files


def log_run(tracker: "Tracker", doc: Mapping[str, Any], job: "JobState", files: list[Path], out_dir: Path,
            error: str | None) -> None:
    """Metrics, step metrics, status and artifacts of one job in its MLflow run (its params were
    logged when it started)."""
    from pipeline import ui

    result = job.result
    criterion = ui.criterion_name(result.criterion) if result is not None else None
    tracker.log_metrics(ui.comparable_metrics(doc["metrics"] or {}, doc["params"] or {}, criterion,
                                              result.cost if result is not None and not error else None))
    series = job.result.series if job.result is not None else {}
    for key, values in series.items():  # online methods: SSE per period, gains over time
        for i, v in enumerate(values):
            tracker.step_metric(key, v, i)
    tracker.flush()
    tracker.set_tags({"status": doc["status"], **({"error": error} if error else {}),
                      **({"verdict": doc["verdict"]} if doc.get("verdict") else {}),
                      **({"criterion": result.criterion or criterion} if result is not None else {}),
                      "mlflow.note.content": ui.job_description(doc)})
    experiment = next((p for p in files if p.name == "experiment.csv"), None)
    if experiment is not None and job.raw is not None:
        from pipeline.recorded import to_frame

        tracker.log_dataset(to_frame(job.raw), experiment, doc.get("data"))
    tracker.log_artifacts(files, out_dir)
    tracker.finish(ok=error is None, status="KILLED" if doc["status"] == "killed" else None)

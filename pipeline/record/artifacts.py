"""The record stage: every file a run writes into its output folder.

``summary.json`` is written first (so a finished result is never lost), then the data
(``experiment.csv`` with its sidecar, ``validation.csv``, ``gains.csv`` of an online run), the tuned
controller (``controller.json``) and the figures (:mod:`pipeline.record.plots`). The MLflow run
gets them afterwards (:mod:`pipeline.tracking.job`).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from methods.core.errors import one_line
from pipeline.data.files import atomic, write_csv
from pipeline.data.recorded import sidecar, sidecar_path, to_frame
from pipeline.record import plots
from pipeline.stages.state import JobState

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
    """Write atomically (:func:`~pipeline.data.files.atomic`): complete or absent."""
    with atomic(path) as tmp:
        tmp.write_text(json.dumps(_clean(doc), indent=2, sort_keys=False) + "\n")
    return path


def write_outputs(out_dir: Path, job: JobState, doc: Mapping[str, Any], error: str | None,
                  figures: bool = True, minimal: bool = False) -> list[Path]:
    """summary.json first (so a finished result is never lost), then data, controller and (unless
    ``figures`` is false: ``plots=false``) the figures; ``minimal`` (``artifacts=minimal``): the
    summary and the controller only. Each file is complete or absent; a file that cannot be written
    raises OSError (the run then fails, and its summary says so)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [write_json(out_dir / SUMMARY, doc)]
    try:
        exp = job.raw
        if job.partial is not None and job.ts is not None and not minimal:  # (a loop stopped by an error or Ctrl-C)
            stopped = "experiment.csv" if exp is None else "stopped_run.csv"
            n = len(job.partial["y"])
            files.append(write_csv(out_dir / stopped, {"t": np.arange(n) * job.ts, **job.partial}, digits=10))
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
    except OSError:
        raise
    except Exception as err:  # a figure that cannot be drawn is a result not written, as a full disk is
        raise OSError(f"{type(err).__name__}: {one_line(err)}") from err
    return files

"""What a run prints for its user at the end: where its results are, how to open its MLflow run, a
few lines of figures (tuned against initial), and the verdict; a sweep's job prints one line; a
sweep or a report prints a markdown table."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

#: Figures of the tuned loop shown beside the initial loop's: (label, metric, initial metric, unit).
FIGURES = (("overshoot", "overshoot_pct", "initial_overshoot_pct", "%"),
           ("settling", "settling_time_s", "initial_settling_time_s", "s"),
           ("GM", "gain_margin_db", None, "dB"), ("PM", "phase_margin_deg", None, "deg"))


def number(v: float | None, digits: int = 4) -> str:
    """A figure with ``digits`` significant digits (never 0.0 for a small non-zero value)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}"


def headline(metrics: Mapping[str, float]) -> str:
    """J0 → J (ratio) when the method has a reference model, else the settling time against the initial."""
    j, j0 = metrics.get("J"), metrics.get("J0")
    if j is not None and j0:
        return f"J0 {number(j0)} → J {number(j)} ({number(j / j0, 3)}×)"
    if j is not None:
        return f"J {number(j)}"
    ts, ts0 = metrics.get("settling_time_s"), metrics.get("initial_settling_time_s")
    if ts is not None:
        return f"settling {number(ts, 3)} s" + (f" (initial {number(ts0, 3)} s)" if ts0 is not None else "")
    pj, pj0 = metrics.get("predicted_J"), metrics.get("predicted_J0")
    if pj is not None and pj0:
        return f"predicted J0 {number(pj0)} → J {number(pj)} ({number(pj / pj0, 3)}×, over the prediction's stretch " \
               "of the record)"
    if pj is not None and j0:
        return f"J0 {number(j0)} → predicted J {number(pj)} ({number(pj / j0, 3)}×)"
    return f"predicted J {number(pj)}" if pj is not None else ""


def run_summary(doc: Mapping[str, Any], out_dir: Path, link: str) -> str:
    """The lines a single run prints at its end."""
    m = doc.get("metrics") or {}
    lines = [f"run folder: {out_dir}"]
    if doc.get("mlflow_run_id"):
        lines.append(f"MLflow run {doc['mlflow_run_id']}: {link}" if link else f"MLflow run {doc['mlflow_run_id']}")
    else:
        lines.append("MLflow: not tracked")
    head = headline(m)
    if head:
        lines.append(head)
    init = doc.get("initial_params") or {}
    gains = "  ".join(f"{k} {number(v, 6)}" + (f" (initial {number(init[k], 6)})" if k in init else "")
                      for k, v in (doc.get("params") or {}).items())
    if gains:
        lines.append("gains " + gains)
    figs = []
    for label, key, key0, unit in FIGURES:
        if key in m:
            initial = f" (initial {number(m[key0], 3)})" if key0 and key0 in m else ""
            figs.append(f"{label} {number(m[key], 3)} {unit}{initial}")
    if figs:
        lines.append(", ".join(figs))
    if "coupling" in m:  # (a multivariable run, whose stage module is loaded already)
        from pipeline.stages.mimo import time_unit_of

        lines.extend(mimo_lines(m, time_unit_of(doc.get("notes"))))
    if "device_samples" in m:  # (a live device: the pacer's record)
        late = f", at worst {number(m['max_late_ms'], 3)} ms late" if m.get("deadline_misses") else ""
        lines.append(f"device: {int(m['device_samples']):,} samples, {int(m['deadline_misses'])} deadlines missed "
                     f"({number(m['deadline_miss_pct'], 2)} %){late}")
    said = next((n.split(" — ")[0] for n in doc.get("notes") or [] if n.startswith("predicted ")), None)
    if said:
        covered = {1.0: " (the validated truth lies in the bands)",
                   0.0: " (the validated truth lies outside a band)"}.get(m.get("prediction_covered"), "")
        if m.get("prediction_missed"):
            covered = " (it misses the validated loop: see the notes)"
        lines.append(f"from the data alone: {said}{covered}")
    lines.append(f"verdict: {doc.get('verdict')}" + (f" ({'; '.join(doc['reasons'])})" if doc.get("reasons") else ""))
    return "\n".join(lines)


def mimo_lines(m: Mapping[str, float], unit: str = "s") -> list[str]:
    """A multivariable run's figures per loop and of the coupling (empty for one loop); times in ``unit``."""
    if "coupling" not in m:
        return []
    lines = []
    k = 1
    while f"overshoot_pct_{k}" in m or f"settling_time_s_{k}" in m or f"J_{k}" in m:
        parts = [f"J {number(m[f'J_{k}'])}" if f"J_{k}" in m else ""]
        for label, key, suffix in (("overshoot", "overshoot_pct", "%"), ("settling", "settling_time_s", unit),
                                   ("GM", "gain_margin_db", "dB"), ("PM", "phase_margin_deg", "deg")):
            if f"{key}_{k}" in m:
                parts.append(f"{label} {number(m[f'{key}_{k}'], 3)} {suffix}")
        lines.append(f"loop {k}: " + ", ".join(p for p in parts if p))
        k += 1
    lines.append(f"coupling (peak off-diagonal step response) {number(m['coupling'], 3)}, min σ(I + L) "
                 f"{number(m.get('min_sv_i_plus_l'), 3)}")
    return lines


def job_line(doc: Mapping[str, Any], folder: str, total: int | None) -> str:
    """The one line a sweep's job prints when it finishes, named by its folder (``3_method=frit,plant=g2``:
    the number the sweep's folders and tables give it, from 0)."""
    where = f"job {folder}" + (f" (of {total})" if total else "")
    if doc.get("status") != "ok":
        return f"{where}: failed: {doc.get('error')}"
    head = headline(doc.get("metrics") or {})
    return f"{where}: {head + ', ' if head else ''}{doc.get('verdict')}"


def markdown_table(df: pd.DataFrame, digits: int = 4) -> str:
    """A GitHub-flavoured markdown table of a pandas frame (``digits`` significant digits)."""
    if df.empty:
        return "(no runs)"

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.{digits}g}"
        return str(v)

    cols = [str(c) for c in df.columns]
    rows = [[fmt(v) for v in row] for row in df.itertuples(index=False)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)

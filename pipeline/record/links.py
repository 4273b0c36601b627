"""Where a user opens a run in the MLflow UI: the classic runs view of an experiment (a sweep's runs
filtered), a run's own page, and the command that serves an embedded store.

MLflow 3 opens an experiment in its GenAI view; ``?workflowType=machine_learning`` asks for the
classic runs table, where runs are grouped, sorted and compared.
"""

from __future__ import annotations

import shlex
from urllib.parse import quote

__all__ = ["runs_url", "ui_link"]


def runs_url(uri: str, experiment_id: str | None, search: str | None = None) -> str:
    """The classic runs view of the experiment (a server's own URL, else mlflow ui's default)."""
    if not experiment_id:
        return ""
    base = uri.rstrip("/") if uri.startswith(("http://", "https://")) else "http://127.0.0.1:5000"
    url = f"{base}/#/experiments/{experiment_id}/runs?workflowType=machine_learning"
    if search:
        url += "&searchFilter=" + quote(search)
    return url


def ui_link(uri: str, experiment_id: str | None, run_id: str | None) -> str:
    """How to open a run: the URL (classic runs view) and, for the embedded store, the command to serve it."""
    if not run_id or not experiment_id:
        return ""
    path = f"#/experiments/{experiment_id}/runs/{run_id}"
    compare = f"\ncompare runs: {runs_url(uri, experiment_id)}"
    if uri.startswith(("http://", "https://")):
        return f"{uri.rstrip('/')}/{path}{compare}"
    return f"mlflow ui --backend-store-uri {shlex.quote(uri)}  then  http://127.0.0.1:5000/{path}{compare}"

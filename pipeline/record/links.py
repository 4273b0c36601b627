"""Where a user opens a run in the MLflow UI: the classic runs view of an experiment (a sweep's runs
filtered and sorted), a run's own page, and the command that serves an embedded store.

MLflow 3 opens an experiment in its GenAI view; ``?workflowType=machine_learning`` asks for the
classic runs table, where runs are grouped, sorted and compared. Its URL holds the filter
(``searchFilter``) and the sort (``orderByKey``, ``orderByAsc``); the chosen columns live in the
browser, not in the URL. The UI's address is ``tracking.ui_url`` (``mlflow ui --port 5001``:
``tracking.ui_url=http://127.0.0.1:5001``), else a tracking server's own, else mlflow ui's default.
"""

from __future__ import annotations

import shlex
from urllib.parse import quote

__all__ = ["DEFAULT_UI", "run_url", "runs_url", "serve_port", "ui_base", "ui_link"]

#: Where ``mlflow ui`` serves by default.
DEFAULT_UI = "http://127.0.0.1:5000"


def ui_base(uri: str, ui_url: str | None = None) -> str:
    """The UI's address: ``ui_url`` if given, else the tracking server's, else mlflow ui's default."""
    if ui_url:
        return ui_url.rstrip("/")
    return uri.rstrip("/") if uri.startswith(("http://", "https://")) else DEFAULT_UI


def runs_url(uri: str, experiment_id: str | None, search: str | None = None, ui_url: str | None = None,
             order_by: str | None = None) -> str:
    """The classic runs view of the experiment: filtered on ``search``, sorted on the metric
    ``order_by`` (lowest first)."""
    if not experiment_id:
        return ""
    url = f"{ui_base(uri, ui_url)}/#/experiments/{experiment_id}/runs?workflowType=machine_learning"
    if search:
        url += "&searchFilter=" + quote(search)
    if order_by:
        url += "&orderByKey=" + quote(f"metrics.`{order_by}`") + "&orderByAsc=true"
    return url


def run_url(uri: str, experiment_id: str, run_id: str, ui_url: str | None = None) -> str:
    """A run's own page."""
    return f"{ui_base(uri, ui_url)}/#/experiments/{experiment_id}/runs/{run_id}"


def ui_link(uri: str, experiment_id: str | None, run_id: str | None, ui_url: str | None = None) -> str:
    """How to open a run: the URL (classic runs view) and, for the embedded store, the command to serve it."""
    if not run_id or not experiment_id:
        return ""
    page = run_url(uri, experiment_id, run_id, ui_url)
    compare = f"\ncompare runs: {runs_url(uri, experiment_id, ui_url=ui_url)}"
    if uri.startswith(("http://", "https://")):
        return f"{page}{compare}"
    return f"mlflow ui --backend-store-uri {shlex.quote(uri)}{serve_port(ui_url)}  then  {page}{compare}"


def serve_port(ui_url: str | None) -> str:
    """`` --port N`` for the ``mlflow ui`` command when ``ui_url`` names a port other than 5000."""
    from urllib.parse import urlparse

    port = urlparse(ui_url).port if ui_url else None
    return f" --port {port}" if port and port != 5000 else ""

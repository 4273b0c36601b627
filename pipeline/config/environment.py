"""What a job reads from the environment the launching process prepared.

The launching process (a Hydra callback, :mod:`pipeline.tracking.callbacks`) resolves the
tracking store once, opens a sweep's parent run and counts its jobs; the jobs, in this process or
in workers, read the results from these variables. Launchers whose workers do not inherit the
environment (a Ray cluster) forward :data:`FORWARDED_ENV` (``${ddtune.forwarded_env:}``).
"""

from __future__ import annotations

import os

__all__ = ["DOWN_ENV", "FORWARDED_ENV", "HTTP_DEFAULTS", "KEYS_ENV", "LAUNCHER_ENV", "PARENT_ENV", "SIZE_ENV",
           "URI_ENV",
           "sweep_keys", "sweep_size"]

#: The tracking store or server every job logs to (MLflow's own variable; a user may set it).
URI_ENV = "MLFLOW_TRACKING_URI"
#: The MLflow run of the sweep, the parent of its jobs' runs.
PARENT_ENV = "DDTUNE_MLFLOW_PARENT_RUN_ID"
#: The number of jobs of the sweep and its swept keys, for the jobs' progress lines and names.
SIZE_ENV = "DDTUNE_SWEEP_SIZE"
KEYS_ENV = "DDTUNE_SWEEP_KEYS"
#: ``host:pid`` of the launching process of a sweep: a job in a worker on that host stops (KILLED)
#: when that process is gone, as after ``kill -9`` of the launcher (its workers would run on).
LAUNCHER_ENV = "DDTUNE_LAUNCHER"
#: Set by the launching process when the tracking server did not answer: jobs skip tracking at once.
DOWN_ENV = "DDTUNE_TRACKING_DOWN"
#: MLflow's HTTP retry settings the pipeline sets unless the user did: a server that is down costs
#: seconds per call, not minutes (MLflow's defaults retry 7 times with a growing back-off).
HTTP_DEFAULTS = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "1", "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
                 "MLFLOW_HTTP_REQUEST_TIMEOUT": "5"}
#: Every variable a job reads, forwarded to workers that do not inherit the environment.
FORWARDED_ENV = (URI_ENV, PARENT_ENV, SIZE_ENV, KEYS_ENV, DOWN_ENV, LAUNCHER_ENV, *HTTP_DEFAULTS,
                 "MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD", "MLFLOW_TRACKING_TOKEN",
                 "MLFLOW_TRACKING_INSECURE_TLS", "MLFLOW_TRACKING_SERVER_CERT_PATH")


def sweep_keys() -> list[str]:
    """The swept keys of the sweep this job belongs to (empty outside a sweep)."""
    return [k for k in os.environ.get(KEYS_ENV, "").split(",") if k]


def sweep_size() -> int | None:
    """The number of jobs of the sweep this job belongs to (None: unknown)."""
    size = os.environ.get(SIZE_ENV, "")
    return int(size) if size.isdigit() else None

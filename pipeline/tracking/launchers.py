"""Hydra's Ray launcher, made to wait for every job of a sweep (the plugin class is
``hydra_plugins.ddtune_launcher.ray_launcher.RayLauncher``, where Hydra looks for launchers).

The plugin's launcher collects the jobs in order and stops at the first whose worker died (a
killed process, a lost node), which ends the sweep: its siblings are abandoned and its parent run is
never closed. :func:`launch_all` waits for all of them; a job whose worker was lost is written
to its folder as a ``"killed"`` summary (the error names what Ray said), so the sweep's table and
failure lines show it and the other jobs keep their results. Its MLflow run, left RUNNING by the lost
process, is closed as KILLED when the sweep ends (:func:`pipeline.tracking.sweep.tracked_jobs`).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, configure_log, filter_overrides, setup_globals
from omegaconf import DictConfig, OmegaConf, open_dict

from pipeline.config.environment import PARENT_ENV, URI_ENV
from pipeline.record.artifacts import SUMMARY, write_json
from pipeline.tracking.store import client

log = logging.getLogger(__name__)


def launch_all(launcher: Any, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
    """Submit every job of the batch to Ray, then await each; a lost worker's job becomes :func:`lost_job`."""
    import ray

    from hydra_plugins.hydra_ray_launcher._launcher_util import launch_job_on_ray, start_ray

    setup_globals()
    configure_log(launcher.config.hydra.hydra_logging, launcher.config.hydra.verbose)
    Path(str(launcher.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
    if "object_store_memory" not in launcher.ray_cfg.init:  # (the plugin's default for a private Ray)
        with open_dict(launcher.ray_cfg):
            launcher.ray_cfg.init["object_store_memory"] = 78643200
    address = launcher.ray_cfg.init.get("address")
    if address and reachable(str(address)) is False:
        launcher_failed(f"hydra/launcher.ray.init.address: nothing answers at {address} (RAY_ADDRESS: the head "
                        f"node's host:port, as `ray start --head` printed it)")
    try:
        start_ray(launcher.ray_cfg.init)
    except Exception as err:  # noqa: BLE001 - no cluster, a wrong address or token: one line, the parent closed
        launcher_failed(f"hydra/launcher: Ray could not be started or joined: {' '.join(str(err).split())[:400]}")
    log.info("Ray launcher: %d jobs", len(job_overrides))
    configs, refs = [], []
    for idx, overrides in enumerate(job_overrides, start=initial_job_idx):
        log.info("\t#%d : %s", idx, " ".join(filter_overrides(overrides)))
        sweep_config = launcher.hydra_context.config_loader.load_sweep_config(launcher.config, list(overrides))
        with open_dict(sweep_config):
            sweep_config.hydra.job.id = f"job_id_for_{idx}"
            sweep_config.hydra.job.num = idx
        configs.append((list(overrides), sweep_config))
        refs.append(launch_job_on_ray(launcher.hydra_context, launcher.ray_cfg.remote, sweep_config,
                                      launcher.task_function, Singleton.get_state()))
    returns = []
    for (overrides, sweep_config), ref in zip(configs, refs, strict=True):
        try:
            returns.append(ray.get(ref))
        except ray.exceptions.RayError as err:  # the worker died: the job is lost, not the sweep
            returns.append(lost_job(overrides, sweep_config, err))
    return returns


def reachable(address: str, timeout: float = 3.0) -> bool | None:
    """Whether a ``host:port`` cluster address accepts a connection (None: not such an address,
    e.g. ``auto`` or ``ray://``, which Ray resolves itself). Ray itself retries for minutes."""
    import socket

    host, _, port = address.rpartition(":")
    if "://" in address or not host or not port.isdigit():
        return None
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            return True
    except OSError:
        return False


def launcher_failed(message: str) -> None:
    """The launcher cannot run the sweep: the sweep's parent run FAILED, one ``error:`` line, exit 1."""
    parent, uri = os.environ.get(PARENT_ENV), os.environ.get(URI_ENV)
    if parent and uri:
        try:
            store = client(uri)
            store.set_tag(parent, "error", message)
            store.set_terminated(parent, status="FAILED")
        except Exception:  # noqa: BLE001 - the next launch closes it
            pass
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(1)


def lost_job(overrides: list[str], sweep_config: DictConfig, err: BaseException) -> JobReturn:
    """The return of a job whose worker was lost (or that raised on it): a summary in its folder,
    ``"killed"`` (or ``"failed"``), with the swept values for the sweep's table."""
    import ray

    reason = " ".join(str(err).split())[:300] or type(err).__name__
    raised = isinstance(err, ray.exceptions.RayTaskError)  # the job raised (not one of the pipeline's errors)
    doc: dict[str, Any] = {
        "status": "failed" if raised else "killed",
        "error": (f"the job raised on its Ray worker: {reason}" if raised
                  else f"its Ray worker was lost ({type(err).__name__}): {reason}"),
        "verdict": None, "reasons": [], "metrics": {}, "params": {}, "mlflow_run_id": None, "notes": []}
    folder = (Path(str(OmegaConf.select(sweep_config, "hydra.sweep.dir")))
              / str(OmegaConf.select(sweep_config, "hydra.sweep.subdir")))
    try:
        (folder / ".hydra").mkdir(parents=True, exist_ok=True)
        write_json(folder / SUMMARY, doc)
        if not (folder / ".hydra" / "overrides.yaml").exists():
            OmegaConf.save(OmegaConf.create(list(overrides)), folder / ".hydra" / "overrides.yaml")
    except OSError as write_err:
        log.warning("the lost job's summary could not be written to %s: %s", folder, write_err)
    log.error("job %s: %s", " ".join(overrides), doc["error"])
    return JobReturn(overrides=overrides, working_dir=str(folder), task_name=str(sweep_config.hydra.job.name),
                     status=JobStatus.COMPLETED, _return_value=doc)

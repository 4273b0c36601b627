"""The pipeline's OmegaConf resolvers, registered on import (in the launching process and in every
worker that runs a job): ``ddtune.job_dirname`` names a sweep job's folder, ``ddtune.forwarded_env``
gives the environment a job needs, for launchers whose workers do not inherit the launching
process's environment (a Ray cluster's ``runtime_env.env_vars``)."""

from __future__ import annotations

import os
import re

from omegaconf import OmegaConf

from pipeline.config.environment import FORWARDED_ENV, sweep_keys


def job_dirname(overrides: str, limit: int = 60) -> str:
    """A sweep job's folder name from its overrides: the swept ones (``case=case3,method=mvrft_d``),
    short and filesystem-safe."""
    keys = set(sweep_keys())
    items = re.split(r",(?=[\w./@+~-]+=)", overrides)
    if keys:
        items = [i for i in items if i.split("=", 1)[0].lstrip("+~") in keys] or items
    name = re.sub(r"[^A-Za-z0-9._=,+-]+", "-", ",".join(items)).strip("-")
    return name[:limit].rstrip("-,") or "job"


def forwarded_env() -> dict[str, str]:
    """The variables of this process that a job reads (:data:`pipeline.config.environment.FORWARDED_ENV`),
    as they are when the launcher starts its workers."""
    return {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}


OmegaConf.register_new_resolver("ddtune.job_dirname", job_dirname, replace=True)
OmegaConf.register_new_resolver("ddtune.forwarded_env", forwarded_env, replace=True)

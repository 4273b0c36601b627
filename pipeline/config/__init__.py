"""The composed config, read once: typed settings (:mod:`~pipeline.config.schema`) and the run's
objects (:mod:`~pipeline.config.compose`), the job's Hydra context (:mod:`~pipeline.config.context`)
and what the launching process hands its jobs (:mod:`~pipeline.config.environment`).

:func:`read` is the one place a run's ``DictConfig`` becomes Python objects; :func:`load` composes
a config from overrides first, as ``python -m pipeline <overrides>`` would (for scripts and studies).
Importing this package registers the ``ddtune.*`` resolvers the configs use.

>>> run = load(["plant=g1", "method=vrft"])
>>> run.components.method.name, run.settings.acquire.initial_params_key
('vrft', 'controller.initial_params')
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from pipeline.config import resolvers  # noqa: F401 - registers the ddtune.* resolvers on import
from pipeline.config.compose import Components, build
from pipeline.config.context import compose_config
from pipeline.config.schema import Settings, TrackingSettings, check_settings, lenient_tracking

__all__ = ["Early", "RunConfig", "early", "load", "read"]


@dataclass(frozen=True, eq=False)
class RunConfig:
    """One run's configuration as objects: its checked settings and its components."""

    settings: Settings
    components: Components


def read(cfg: DictConfig, launch_dir: Path | None = None) -> RunConfig:
    """The settings and components of a composed config (relative data paths from ``launch_dir``).

    Raises
    ------
    ConfigError
        On any bad value, naming its key.
    """
    settings = check_settings(OmegaConf.to_container(cfg, resolve=True))
    return RunConfig(settings, build(cfg, settings, launch_dir))


def load(overrides: Sequence[str] = (), launch_dir: Path | None = None) -> RunConfig:
    """:func:`read` of the config that ``overrides`` compose."""
    return read(compose_config(overrides), launch_dir or Path.cwd())


@dataclass(frozen=True)
class Early:
    """What the orchestrator reads of a config before checking it, to record a run that fails on it.

    Attributes
    ----------
    seed : int or None
        The top-level ``seed`` (None: not a whole number, which is the run's error).
    tracking : TrackingSettings
        Where to track the run (its valid keys, else the defaults).
    initial_params : dict
        The configured initial gains, as far as they are numbers.
    """

    seed: int | None
    tracking: TrackingSettings
    initial_params: dict[str, float]


def early(cfg: DictConfig) -> Early:
    """The :class:`Early` reading of ``cfg``: never raises (a bad value is reported by :func:`read`)."""
    values = _container(cfg)
    seed = values.get("seed", 0)
    seed = seed if isinstance(seed, int) and not isinstance(seed, bool) else None
    tracking = lenient_tracking({"tracking": _container(cfg.get("tracking") or {})})
    return Early(seed, tracking, _gains(values))


def _container(node: Any) -> dict[str, Any]:
    """A config node as plain containers, resolved where it can be (a broken interpolation is the run's error)."""
    try:
        return OmegaConf.to_container(node, resolve=True)
    except Exception:  # noqa: BLE001 - any resolver error
        return OmegaConf.to_container(node, resolve=False)


def _gains(values: Mapping[str, Any]) -> dict[str, float]:
    nodes = [values.get(k) if isinstance(values.get(k), Mapping) else {} for k in ("acquire", "controller")]
    spec = nodes[0].get("initial_params") or nodes[1].get("initial_params")
    try:
        return {k: float(v) for k, v in spec.items()} if isinstance(spec, Mapping) else {}
    except (TypeError, ValueError):
        return {}

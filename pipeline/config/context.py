"""Hydra's side of a job, read once: where the configs are, the running job's context (its folders,
choices, overrides, sweep), the composition of a config from overrides, and a sweep's axes.

Everything of Hydra's that the pipeline reads passes here; the stages below the orchestrator see
the :class:`JobContext` and typed settings, never Hydra's config objects.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from pipeline.config.environment import sweep_keys
from pipeline.config.schema import TrackingSettings, lenient_failing, tracking_settings

__all__ = ["JobContext", "LaunchSpec", "compose_config", "config_dir", "config_values", "flatten", "job_context",
           "launch_spec", "pin_sweep_dir", "raw_values", "sweep_axes"]

log = logging.getLogger("pipeline")


def config_dir() -> Path:
    """The project's configs: ``pipeline/conf`` in an installed wheel, ``conf/`` beside the
    package in a checkout (and an editable install)."""
    here = Path(__file__).resolve().parents[1]
    packaged = here / "conf"
    return packaged if packaged.is_dir() else here.parent / "conf"


@dataclass(frozen=True)
class JobContext:
    """The running job as Hydra launched it.

    Attributes
    ----------
    out_dir, launch_dir : Path
        The job's output folder, and the folder the pipeline was launched in (relative data paths
        and the default store are taken from it).
    multirun : bool
        Whether the job is one of a sweep.
    choices : dict
        The group choices (``plant``, ``method``, ...; Hydra's own left out).
    overrides : tuple of str
        The job's overrides as typed (interpolations unresolved).
    job_num, job_name : int, str
    sweep_dir : Path or None
        The sweep's folder (a sweep's job).
    launcher : str or None
        The ``hydra/launcher`` choice.
    """

    out_dir: Path
    launch_dir: Path
    multirun: bool = False
    choices: Mapping[str, str | None] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()
    job_num: int = 0
    job_name: str = "pipeline"
    sweep_dir: Path | None = None
    launcher: str | None = None

    @property
    def given(self) -> dict[str, str]:
        """The job's value overrides as key → value (``+``/``~`` stripped)."""
        pairs = (o.split("=", 1) for o in self.overrides if "=" in o)
        return {k.lstrip("+~"): v for k, v in pairs}

    @property
    def typed_keys(self) -> tuple[str, ...]:
        """The config keys whose values were typed (not group choices)."""
        return tuple(k for k in self.given if k not in self.choices and "@" not in k)

    def swept(self) -> dict[str, str]:
        """The sweep's own keys and this job's values of them, in the sweep's order."""
        given = self.given
        return {k: given[k] for k in sweep_keys() if k in given}

    def label(self) -> str:
        """The swept choices of a sweep's job, e.g. ``case=case3,method=mvrft_d`` (all overrides
        when the sweep's keys are unknown)."""
        keys = sweep_keys()
        return ",".join(o for o in self.overrides if not keys or o.split("=", 1)[0].lstrip("+~") in keys)


def job_context() -> JobContext:
    """The context of the job Hydra is running."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    return JobContext(out_dir=Path(hc.runtime.output_dir), launch_dir=Path(hc.runtime.cwd), multirun=multirun,
                      choices={k: v for k, v in hc.runtime.choices.items() if not k.startswith("hydra")},
                      overrides=tuple(str(o) for o in OmegaConf.to_container(hc.overrides.task, resolve=False)),
                      job_num=int(hc.job.num) if multirun else 0, job_name=str(hc.job.name),
                      sweep_dir=Path(str(hc.sweep.dir)).resolve() if multirun else None,
                      launcher=hc.runtime.choices.get("hydra/launcher"))


def compose_config(overrides: Sequence[str] = (), return_hydra_config: bool = False) -> DictConfig:
    """The config ``python -m pipeline <overrides>`` composes (inside a running Hydra app too), each
    shape of overrides once per process (``hydra_plugins.ddtune_launcher._loader``)."""
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return _compose(overrides, return_hydra_config)
    with initialize_config_dir(version_base="1.3", config_dir=str(config_dir())):
        return _compose(overrides, return_hydra_config)


def _compose(overrides: Sequence[str], return_hydra_config: bool) -> DictConfig:
    """Hydra's ``compose`` through :class:`ShapeCachingConfigLoader` over the running Hydra's search
    path (its own loader put back after)."""
    from hydra import compose
    from hydra.core.global_hydra import GlobalHydra

    from hydra_plugins.ddtune_launcher._loader import ShapeCachingConfigLoader

    hydra = GlobalHydra.instance().hydra
    assert hydra is not None
    own = hydra.config_loader
    hydra.config_loader = ShapeCachingConfigLoader.of(own)
    try:
        return compose("config", overrides=list(overrides), return_hydra_config=return_hydra_config)
    finally:
        hydra.config_loader = own


def flatten(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Dotted keys → string values (lists kept whole, as their repr)."""
    out: dict[str, str] = {}
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            if not v:
                out[key] = "{}"
            out.update(flatten(v, key + "."))
        else:
            out[key] = str(v)[:6000]
    return out


def raw_values(cfg: DictConfig) -> dict[str, str]:
    """The job's config flattened as composed, interpolations unresolved (``${seed}``)."""
    return flatten(OmegaConf.to_container(cfg, resolve=False))


def config_values(cfg: DictConfig) -> dict[str, str]:
    """The job's config flattened (unresolved where an interpolation is broken: that is the run's error)."""
    try:
        return flatten(OmegaConf.to_container(cfg, resolve=True))
    except Exception:  # noqa: BLE001 - any resolver error; the unresolved values are still what was typed
        return raw_values(cfg)


def sweep_axes(config: DictConfig) -> dict[str, list[str]]:
    """The swept keys of a sweep and their values, from the command line and the preset's
    ``hydra.sweeper.params`` (the command line wins for a key given in both)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    typed = [str(o) for o in OmegaConf.to_container(config.hydra.overrides.task, resolve=False)]
    node = config.hydra.sweeper.get("params")
    params = OmegaConf.to_container(node, resolve=False) if OmegaConf.is_config(node) else dict(node or {})
    given = {o.split("=", 1)[0] for o in typed}
    lines = [f"{k}={v}" for k, v in params.items() if k not in given] + typed
    axes = {}
    for override in OverridesParser.create().parse_overrides(lines):
        if override.is_sweep_override():
            axes[override.get_key_element()] = list(override.sweep_string_iterator())
    return axes


@dataclass(frozen=True)
class LaunchSpec:
    """What the launching process (:mod:`pipeline.tracking.callbacks`) reads of a run or sweep config.

    Attributes
    ----------
    tracking : TrackingSettings or None
        Where the jobs are tracked (None: a bad ``tracking`` value, which each job reports).
    failing : frozenset of str
        The verdicts that fail a job (``fail_on``, ``strict``).
    run_dir, sweep_dir : Path
        The folders Hydra writes into (as configured, relative to the launch folder).
    overrides : list of str
        The overrides as typed (interpolations in them, ``${hydra:job.num}``, belong to the jobs).
    axes : dict or None
        A sweep's swept keys and their values (empty for a single run; None: unknown).
    launcher, preset : str or None
        The ``hydra/launcher`` and ``experiment`` choices.
    """

    tracking: TrackingSettings | None
    failing: frozenset[str]
    run_dir: Path
    sweep_dir: Path
    overrides: list[str]
    axes: dict[str, list[str]] | None
    launcher: str | None
    preset: str | None


def launch_spec(config: DictConfig, sweep: bool = False) -> LaunchSpec:
    """The launching process's reading of ``config`` (never raises on a bad run value: each job does)."""
    try:
        tracking: TrackingSettings | None = tracking_settings(
            {"tracking": OmegaConf.to_container(config.get("tracking") or {}, resolve=True)})
    except Exception:  # noqa: BLE001 - a bad value or interpolation: each job fails on it, in one line
        tracking = None
    axes: dict[str, list[str]] | None = {}
    if sweep:
        try:
            axes = sweep_axes(config)
        except Exception as err:  # noqa: BLE001 - progress lines and names are a convenience
            log.debug("sweep axes unknown: %s", err)
            axes = None
    choices = config.hydra.runtime.choices
    return LaunchSpec(tracking=tracking,
                      failing=lenient_failing(OmegaConf.to_container(config, resolve=False)),
                      run_dir=Path(str(config.hydra.run.dir)), sweep_dir=Path(str(config.hydra.sweep.dir)),
                      overrides=[str(o) for o in OmegaConf.to_container(config.hydra.overrides.task, resolve=False)],
                      axes=axes, launcher=choices.get("hydra/launcher"), preset=choices.get("experiment"))


def pin_sweep_dir(config: DictConfig) -> None:
    """Make the sweep folder absolute (as resolved here, its timestamp included) for every job:
    workers of a Ray cluster run in their own folder and would put a relative one there."""
    folder = Path(str(config.hydra.sweep.dir)).resolve()
    quoted = "'" + str(folder).replace("\\", "\\\\").replace("'", "\\'") + "'"
    with read_write(config.hydra.overrides), open_dict(config.hydra.overrides):
        config.hydra.overrides.hydra.append(f"hydra.sweep.dir={quoted}")

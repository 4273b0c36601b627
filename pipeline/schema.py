"""The typed schema of the run's own keys (``seed``, ``acquire``, ``validate``, ``tracking``,
``plots``, ``strict``, ``fail_on``), checked before any work: a wrong type or range is one
:class:`~methods.core.errors.ConfigError` naming its key, never a silent default or a traceback.

The group configs (plant, data, controller, method, optimiser) are checked by the classes they
instantiate; their values may not hold a nested ``_target_`` (a config value that would instantiate
an arbitrary callable): :func:`refuse_nested_targets`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from methods.core.errors import ConfigError

#: The groups instantiated from their ``_target_``; no value inside them may carry another one.
GROUPS = ("plant", "data", "controller", "method", "optimiser")


def _int(value: Any, key: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(key, f"must be a whole number >= {low}, got {value!r}")
    return int(value)


def _number(value: Any, key: str, low: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < low:
        raise ConfigError(key, f"must be a finite number >= {low:g}, got {value!r}")
    return float(value)


def _bool(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(key, f"must be true or false, got {value!r}")
    return value


def _text(value: Any, key: str, empty: bool = False) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or (not empty and not value.strip()):
        raise ConfigError(key, f"must be a non-empty string, got {value!r}")
    return value


@dataclass(frozen=True)
class Acquire:
    loop: str = "closed"
    initial_params: Mapping[str, float] | None = None
    warmup_s: float = 0.0
    repeats: int = 1

    @classmethod
    def check(cls, node: Mapping[str, Any]) -> "Acquire":
        loop = node.get("loop", "closed")
        if loop not in ("closed", "open"):
            raise ConfigError("acquire.loop", f"expected closed or open, got {loop!r}")
        gains = node.get("initial_params")
        if gains is not None and not isinstance(gains, Mapping):
            raise ConfigError("acquire.initial_params", f"expected named gains {{KP: .., KI: ..}} or null, got {gains!r}")
        return cls(loop, gains, _number(node.get("warmup_s", 0.0), "acquire.warmup_s"),
                   _int(node.get("repeats", 1), "acquire.repeats", 1))


@dataclass(frozen=True)
class Validate:
    reference: Mapping[str, Any] | None = None
    repeats: int = 1
    predictor: str = "auto"

    @classmethod
    def check(cls, node: Mapping[str, Any]) -> "Validate":
        from methods.predict import PREDICTORS

        reference = node.get("reference")
        if reference is not None and not isinstance(reference, Mapping):
            raise ConfigError("validate.reference", f"expected a data-source config or null, got {reference!r}")
        predictor = node.get("predictor", "auto")
        predictor = "none" if predictor is None else predictor
        if predictor not in PREDICTORS:
            raise ConfigError("validate.predictor", f"unknown predictor {predictor!r}; choose one of "
                                                    f"{', '.join(PREDICTORS)}")
        return cls(reference, _int(node.get("repeats", 1), "validate.repeats", 1), predictor)


@dataclass(frozen=True)
class Tracking:
    enabled: bool = True
    uri: str | None = None
    root: str | None = None
    experiment: str = "ddtune"
    required: bool = False

    @classmethod
    def check(cls, node: Mapping[str, Any]) -> "Tracking":
        root = _text(node.get("root"), "tracking.root")
        if root is not None and Path(root).exists() and not Path(root).is_dir():
            raise ConfigError("tracking.root", f"{root} is a file, not a folder for the store")
        return cls(_bool(node.get("enabled", True), "tracking.enabled"), _text(node.get("uri"), "tracking.uri"), root,
                   _text(node.get("experiment", "ddtune"), "tracking.experiment") or "ddtune",
                   _bool(node.get("required", False), "tracking.required"))


@dataclass(frozen=True)
class Settings:
    """The run's own keys, checked."""

    seed: int = 0
    acquire: Acquire = field(default_factory=Acquire)
    validate: Validate = field(default_factory=Validate)
    tracking: Tracking = field(default_factory=Tracking)
    plots: bool = True
    strict: bool = False
    artifacts: str = "all"


#: Top-level keys besides the groups and the run's own (set by presets, Hydra or its launchers).
OTHER_KEYS = {"experiment", "case", "reference_model", "fail_on", "hydra"}


def check_settings(cfg: Mapping[str, Any]) -> Settings:
    """The run's own keys of a composed config (resolved), checked (see the module doc)."""
    def node(key: str) -> Mapping[str, Any]:
        value = cfg.get(key)
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise ConfigError(key, f"expected a mapping of {key} settings, got {value!r}")
        return value

    known = {f.name for f in fields(Settings)} | set(GROUPS) | OTHER_KEYS
    for key in cfg:
        if key not in known:
            raise ConfigError(str(key), f"unknown top-level key; the run's keys are {', '.join(sorted(known - OTHER_KEYS))}")
    for group in GROUPS:
        refuse_nested_targets(cfg.get(group), group)
    return Settings(seed=_int(cfg.get("seed", 0), "seed", 0), acquire=Acquire.check(node("acquire")),
                    validate=Validate.check(node("validate")), tracking=Tracking.check(node("tracking")),
                    plots=_bool(cfg.get("plots", True), "plots"), strict=_bool(cfg.get("strict", False), "strict"),
                    artifacts=_choice(cfg.get("artifacts", "all"), "artifacts", ARTIFACTS))


#: What a run writes and logs: everything, or its summary and tuned controller (thousand-job studies).
ARTIFACTS = ("all", "minimal")


def _choice(value: Any, key: str, options: tuple[str, ...]) -> str:
    if value not in options:
        raise ConfigError(key, f"must be one of {', '.join(options)}, got {value!r}")
    return str(value)


def refuse_nested_targets(value: Any, key: str) -> None:
    """A ``_target_`` anywhere inside a group's values is refused: no group config instantiates
    nested objects, and a config value must never name a callable to run."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            here = f"{key}.{k}"
            if k == "_target_" and key.count(".") > 0:
                raise ConfigError(key, f"a nested _target_ ({v!r}) is not allowed: config values are data, "
                                       "not objects to instantiate")
            refuse_nested_targets(v, here)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            refuse_nested_targets(v, f"{key}[{i}]")

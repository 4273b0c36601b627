"""The run's own keys (``seed``, ``acquire``, ``validate``, ``tracking``, ``plots``, ``artifacts``,
``strict``, ``fail_on``) as typed, checked settings: read once, by :func:`check_settings`, from the
composed config; a wrong type or range is one :class:`~methods.core.errors.ConfigError` naming its
key (:mod:`methods.core.checks`), never a silent default or a traceback.

The group configs (plant, data, controller, method, optimiser) are checked by the classes they
instantiate (:mod:`pipeline.config.compose`); their values may not hold a nested ``_target_`` (a
config value that would instantiate an arbitrary callable): :func:`refuse_nested_targets`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from methods.core import checks
from methods.core.errors import ConfigError
from methods.predict import PREDICTORS

__all__ = [
    "VERDICTS",
    "AcquireSettings",
    "Settings",
    "TrackingSettings",
    "ValidateSettings",
    "allowed_target",
    "check_settings",
    "lenient_failing",
    "lenient_tracking",
    "refuse_nested_targets",
]

#: The groups instantiated from their ``_target_``; no value inside them may carry another one.
GROUPS = ("plant", "data", "controller", "method", "optimiser")
#: The verdicts of a completed run, best first (``fail_on`` names some of them).
VERDICTS = ("improved", "no_better", "suspect", "unstable")
#: What a run writes and logs: everything, or its summary and tuned controller (thousand-job studies).
ARTIFACTS = ("all", "minimal")
#: Top-level keys besides the groups and the run's own (set by presets, Hydra or its launchers).
OTHER_KEYS = ("experiment", "case", "reference_model", "hydra")
#: Named gains, as the errors describe them.
GAINS = "named gains {KP: .., KI: ..} or null"


@dataclass(frozen=True)
class AcquireSettings:
    """How the initial experiment is run (``acquire.*``).

    Attributes
    ----------
    loop : {"closed", "open"}
        Closed loop with the initial controller, or u = the data signal.
    initial_params : mapping or None
        The initial controller's gains: ``acquire.initial_params``, else the controller group's
        ``initial_params`` (None: neither gives any).
    initial_params_key : str
        Which of the two keys they come from (named in errors about them).
    warmup_s : float
        Run the loop this long at the reference's initial value first and record only what follows
        (an operating point reached before the experiment, as on a real machine); null is 0.
    repeats : int
        Run the experiment this many times with independent noise, kept for time-synchronous averaging.
    dry_run : bool
        Print the planned experiment and stop, touching no plant (``acquire.dry_run``).
    """

    loop: str = "closed"
    initial_params: Mapping[str, float] | None = None
    initial_params_key: str = "acquire.initial_params"
    warmup_s: float = 0.0
    repeats: int = 1
    dry_run: bool = False


@dataclass(frozen=True)
class ValidateSettings:
    """The validation run and the prediction (``validate.*``).

    Attributes
    ----------
    reference : mapping or None
        A data-source config for the validation run (None: the experiment's own reference).
    repeats : int
        Average this many validation runs (time-synchronous), like ``acquire.repeats``.
    predictor : str
        One of :data:`methods.predict.PREDICTORS` (null is ``none``).
    """

    reference: Mapping[str, Any] | None = None
    repeats: int = 1
    predictor: str = "auto"


@dataclass(frozen=True)
class TrackingSettings:
    """Where the run is tracked (``tracking.*``)."""

    enabled: bool = True
    uri: str | None = None
    root: str | None = None
    experiment: str = "ddtune"
    required: bool = False
    ui_url: str | None = None


@dataclass(frozen=True)
class Settings:
    """The run's own keys, checked."""

    seed: int = 0
    acquire: AcquireSettings = field(default_factory=AcquireSettings)
    validate: ValidateSettings = field(default_factory=ValidateSettings)
    tracking: TrackingSettings = field(default_factory=TrackingSettings)
    plots: bool = True
    artifacts: str = "all"
    strict: bool = False
    fail_on: frozenset[str] = frozenset()

    @property
    def figures(self) -> bool:
        """Whether the run draws its figures (``plots=true`` and ``artifacts=all``)."""
        return self.plots and self.artifacts != "minimal"

    @property
    def failing(self) -> frozenset[str]:
        """The verdicts that make a completed run exit 1 (``fail_on``, or every bad one with ``strict``)."""
        return self.fail_on | (frozenset(VERDICTS[1:]) if self.strict else frozenset())


def _node(cfg: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    value = cfg.get(key)
    return {} if value is None else checks.mapping(value, key, f"a mapping of {key} settings")


def acquire_settings(cfg: Mapping[str, Any]) -> AcquireSettings:
    node = _node(cfg, "acquire")
    own = node.get("initial_params")
    group = (cfg.get("controller") or {}).get("initial_params") if isinstance(cfg.get("controller"), Mapping) else None
    key = "acquire.initial_params" if own is not None else "controller.initial_params"
    gains = checks.optional(checks.mapping, own if own is not None else group, key, GAINS)
    return AcquireSettings(loop=checks.choice(node.get("loop", "closed"), "acquire.loop", ("closed", "open")),
                           initial_params=None if gains is None else dict(gains), initial_params_key=key,
                           warmup_s=checks.optional(checks.nonnegative, node.get("warmup_s", 0.0), "acquire.warmup_s",
                                                    unit="seconds") or 0.0,
                           repeats=checks.whole(node.get("repeats", 1), "acquire.repeats", 1, checks.LIMITS["repeats"]),
                           dry_run=checks.boolean(node.get("dry_run", False), "acquire.dry_run"))


def validate_settings(cfg: Mapping[str, Any]) -> ValidateSettings:
    node = _node(cfg, "validate")
    reference = checks.optional(checks.mapping, node.get("reference"), "validate.reference",
                                "a data-source config or null")
    predictor = node.get("predictor", "auto")
    return ValidateSettings(reference=reference,
                            repeats=checks.whole(node.get("repeats", 1), "validate.repeats", 1,
                                                 checks.LIMITS["repeats"]),
                            predictor=checks.choice("none" if predictor is None else predictor, "validate.predictor",
                                                    PREDICTORS))


def tracking_settings(cfg: Mapping[str, Any]) -> TrackingSettings:
    node = _node(cfg, "tracking")
    root = checks.optional(checks.text, node.get("root"), "tracking.root")
    if root is not None and Path(root).exists() and not Path(root).is_dir():
        raise ConfigError("tracking.root", f"{root} is a file, not a folder for the store")
    return TrackingSettings(enabled=checks.boolean(node.get("enabled", True), "tracking.enabled"),
                            uri=checks.optional(checks.text, node.get("uri"), "tracking.uri"), root=root,
                            experiment=checks.text(node.get("experiment", "ddtune"), "tracking.experiment"),
                            required=checks.boolean(node.get("required", False), "tracking.required"),
                            ui_url=_ui_url(node.get("ui_url")))


def _ui_url(value: Any) -> str | None:
    url = checks.optional(checks.text, value, "tracking.ui_url")
    if url is not None and not url.startswith(("http://", "https://")):
        raise ConfigError("tracking.ui_url", f"must be the UI's address, e.g. http://127.0.0.1:5001, got {url!r}")
    return url


def lenient_tracking(cfg: Mapping[str, Any]) -> TrackingSettings:
    """The tracking settings of a config that may be bad (its bad values are the run's error, which
    is recorded where the valid ones, or the defaults, put the store): never raises. Values left
    unresolved (``${...}``: a broken interpolation) count as bad."""
    node = cfg.get("tracking") if isinstance(cfg.get("tracking"), Mapping) else {}
    if not any(isinstance(v, str) and "${" in v for v in node.values()):
        try:
            return tracking_settings(cfg)
        except ConfigError:
            pass
    good = {k: v for k, v in node.items() if k in ("uri", "root", "experiment", "ui_url") and isinstance(v, str)
            and v.strip() and "${" not in v and not (k == "root" and Path(v).is_file())}
    return TrackingSettings(required=node.get("required") is True, **good)


def lenient_failing(cfg: Mapping[str, Any]) -> frozenset[str]:
    """The verdicts that fail a run, of a config that may be bad (a bad ``fail_on`` or ``strict``
    fails each job already): never raises."""
    try:
        strict = checks.boolean(cfg.get("strict", False), "strict")
        return Settings(strict=strict, fail_on=fail_on(cfg)).failing
    except ConfigError:
        return frozenset()


def fail_on(cfg: Mapping[str, Any]) -> frozenset[str]:
    chosen = cfg.get("fail_on") or []
    chosen = [chosen] if isinstance(chosen, str) else list(chosen)
    bad = [v for v in chosen if v not in VERDICTS]
    if bad:
        raise ConfigError("fail_on", f"unknown verdict(s) {bad}; choose from {', '.join(VERDICTS)}")
    return frozenset(chosen)


def check_settings(cfg: Mapping[str, Any]) -> Settings:
    """The run's own keys of a composed config (resolved to plain containers), checked."""
    known = {"seed", "acquire", "validate", "tracking", "plots", "artifacts", "strict", "fail_on", *GROUPS, *OTHER_KEYS}
    for key in cfg:
        if key not in known:
            raise ConfigError(str(key), f"unknown top-level key; the run's keys are "
                                        f"{', '.join(sorted(known - set(OTHER_KEYS)))}")
    for group in GROUPS:
        refuse_nested_targets(cfg.get(group), group)
    for top in sorted(set(cfg) - set(GROUPS) - {"hydra"}, key=str):  # (validate.reference: a group of its own)
        value = cfg.get(top)
        if top == "validate" and isinstance(value, Mapping):
            refuse_nested_targets({k: v for k, v in value.items() if k != "reference"}, top, own=False)
            refuse_nested_targets(value.get("reference"), "validate.reference")
        else:
            refuse_nested_targets(value, str(top), own=False)
    return Settings(seed=checks.whole(cfg.get("seed", 0), "seed", 0), acquire=acquire_settings(cfg),
                    validate=validate_settings(cfg), tracking=tracking_settings(cfg),
                    plots=checks.boolean(cfg.get("plots", True), "plots"),
                    artifacts=checks.choice(cfg.get("artifacts", "all"), "artifacts", ARTIFACTS),
                    strict=checks.boolean(cfg.get("strict", False), "strict"), fail_on=fail_on(cfg))


#: The packages whose classes a group's own ``_target_`` may name: the project's (a user's new
#: method or plant lives in them too). Anything else (``builtins.open``, ``shutil.copyfile``) is refused.
TARGET_PACKAGES = ("plants.", "methods.", "pipeline.")


def allowed_target(target: Any, key: str) -> str:
    """A group's own ``_target_``, refused unless it names a class of the project's packages."""
    if not isinstance(target, str) or not target.startswith(TARGET_PACKAGES) or not target.replace(".", "").replace(
            "_", "").isalnum():
        raise ConfigError(key, f"{target!r} is not one of the project's classes (a _target_ must name a class in "
                               f"{', '.join(p.rstrip('.') for p in TARGET_PACKAGES)}; choose a group option instead, "
                               "e.g. plant=g1)")
    return target


def refuse_nested_targets(value: Any, key: str, own: bool = True) -> None:
    """A ``_target_`` anywhere inside a group's values is refused (the group's own, at the top, is
    its class): no group config instantiates nested objects, and a config value must never name a
    callable to run."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            if k == "_target_" and not own:
                raise ConfigError(key, f"a nested _target_ ({v!r}) is not allowed: config values are data, "
                                       "not objects to instantiate")
            refuse_nested_targets(v, f"{key}.{k}", own=False)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            refuse_nested_targets(v, f"{key}[{i}]", own=False)

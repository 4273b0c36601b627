"""Composition: the configured objects of one run, built once from the composed Hydra config.

Every config group is instantiated from its ``_target_`` (non-recursively: a group's values are
data) with errors that name ``group.<key>``. Entries that are settings of the pipeline rather than
constructor arguments (``controller.initial_params``, ``method.prefilter``) are taken out first;
they are read by :mod:`pipeline.config.schema`. ``reference_model: auto`` is resolved here, to the
plant's own reference model or to one scaled to the experiment's loop.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from methods.base import Method, OfflineMethod, OnlineMethod
from methods.core import checks
from methods.core.analysis import characteristic_polynomial, require_stabilising
from methods.core.controllers import LinearController
from methods.core.errors import ConfigError
from methods.core.seeds import Streams
from methods.core.step import period_of, step_index, step_segment
from methods.core.transfer import DiscreteTF
from methods.optim.base import NoSearch, Solver
from pipeline.config.schema import Settings, allowed_target, refuse_nested_targets
from pipeline.data.recorded import RecordedData
from pipeline.data.sources import Signal
from plants.base import Plant
from plants.mimo import MIMOPlant

__all__ = ["Components", "build", "instantiate_group", "make_controller"]

log = logging.getLogger("pipeline")

#: Config entries read by the pipeline (:mod:`pipeline.config.schema`), not passed to the group's constructor.
PIPELINE_KEYS = {"controller": ("initial_params",), "method": ("prefilter",)}


@dataclass(frozen=True, eq=False)
class Components:
    """The objects of one run.

    Attributes
    ----------
    plant : Plant, MIMOPlant or None
        The simulated plant (None for recorded data); a multivariable one runs
        :mod:`pipeline.stages.mimo`.
    recording : RecordedData or None
        The recorded experiment (``plant=recorded``).
    source : Signal or None
        The data source of a simulated experiment.
    controller_factory : callable
        ``ts -> LinearController``.
    method : OfflineMethod or OnlineMethod
    solver : Solver or None
        None for online methods.
    prefilter : tuple
        The ``method.prefilter`` steps.
    streams : Streams
        The run's random streams.
    validation_source : Signal or None
        The reference of the validation run (``validate.reference``); None: the experiment's own.
    notes : tuple of str
        What composition chose for the user (an automatic reference model).
    """

    plant: Plant | MIMOPlant | None
    recording: RecordedData | None
    source: Signal | None
    controller_factory: Callable[..., LinearController]
    method: Method
    solver: Solver | None
    prefilter: tuple[Any, ...]
    streams: Streams
    validation_source: Signal | None = None
    notes: tuple[str, ...] = ()


def instantiate_group(cfg: DictConfig, group: str, **kwargs: Any) -> Any:
    """``hydra.utils.instantiate`` of one config group, with errors that name ``group.<key>``."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    node = OmegaConf.select(cfg, group)
    if node is None:
        raise ConfigError(group, "missing config group")
    if "_target_" not in node:
        raise ConfigError(group, "has no _target_")
    allowed_target(node.get("_target_"), f"{group}._target_")
    strip = PIPELINE_KEYS.get(group.split(".")[-1], ())
    if any(k in node for k in strip):
        node = OmegaConf.masked_copy(node, [k for k in node if k not in strip])
    refuse_nested_targets(OmegaConf.to_container(node, resolve=False), group)
    try:  # (not recursive: a group's values are data; a nested _target_ was refused above)
        return instantiate(node, _convert_="all", _recursive_=False, **kwargs)
    except InstantiationException as err:
        cause = err.__cause__ or err
        while isinstance(cause, InstantiationException) and cause.__cause__ is not None:
            cause = cause.__cause__
        if isinstance(cause, ConfigError):
            raise cause.within(group) from None
        if isinstance(cause, TypeError) and (unknown := _unknown_setting(cause, node.get("_target_"), group)):
            raise unknown from None
        msg = " ".join(str(cause).split()) if str(cause) else type(cause).__name__  # (whole, on one line)
        raise ConfigError(group, msg) from None
    except ConfigError as err:
        raise err.within(group) from None


def settings_of(target: str) -> list[str] | None:
    """The keyword settings the class or function ``target`` (a ``_target_`` path) takes (None:
    it cannot be found)."""
    import inspect

    from hydra.utils import get_object

    try:
        params = inspect.signature(get_object(target)).parameters.values()
    except (ValueError, TypeError, ImportError, AttributeError):
        return None
    return [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"]


def _unknown_setting(err: TypeError, target: str, group: str) -> ConfigError | None:
    """A constructor's ``unexpected keyword argument 'x'`` as the key a user wrote, the settings the
    group takes and the closest one (``plant.nosie_std: ... did you mean noise_std?``)."""
    import difflib
    import re

    found = re.search(r"unexpected keyword argument '([^']+)'", str(err))
    if not found:
        return None
    key = found.group(1)
    known = settings_of(target)
    if known is None:
        return None
    close = difflib.get_close_matches(key, known, n=1)
    hint = f": did you mean {group}.{close[0]}?" if close else ""
    return ConfigError(f"{group}.{key}", f"not a setting of {target.rpartition('.')[2]} ({group}); its settings are "
                                         f"{', '.join(known)}{hint}")


def _seed(cfg: DictConfig, key: str) -> int | None:
    """A consumer's own seed number (``data.seed``, ...): a whole number >= 0, or None where unset."""
    return checks.optional(checks.whole, OmegaConf.select(cfg, key), key, 0)


def _seeded(cfg: DictConfig, group: str, stream: Callable[[], Any]) -> dict[str, Any]:
    """The group's seed replaced by its own stream of the run (groups without a seed: nothing)."""
    return {"seed": stream()} if "seed" in (cfg.get(group) or {}) else {}


def make_controller(factory: Callable[..., LinearController], ts: float) -> LinearController:
    """The controller parameterisation at sampling time ``ts``."""
    try:
        return factory(ts=ts)
    except ConfigError as err:
        raise err.within("controller") from None
    except TypeError as err:
        raise ConfigError("controller", str(err)) from None


def build(cfg: DictConfig, settings: Settings, launch_dir: Path | None = None) -> Components:
    """Instantiate the plant (or recorded data), data source, controller factory, method and solver."""
    streams = Streams(seed=settings.seed, data_seed=_seed(cfg, "data.seed"), plant_seed=_seed(cfg, "plant.seed"),
                      optimiser_seed=_seed(cfg, "optimiser.seed"))
    target = instantiate_group(cfg, "plant")
    plant = target if isinstance(target, Plant | MIMOPlant) else None
    recording = target if isinstance(target, RecordedData) else None
    if plant is None and recording is None:
        raise ConfigError("plant._target_", f"{type(target).__name__} is neither a plant nor recorded data")
    source = instantiate_group(cfg, "data", **_seeded(cfg, "data", streams.data)) if plant is not None else None
    factory = instantiate_group(cfg, "controller", _partial_=True)
    notes: list[str] = []
    spec = OmegaConf.select(cfg, "method.reference_model")
    if OmegaConf.is_dict(spec) and spec.get("auto") and spec.get("num") is None and spec.get("den") is None \
            and not (isinstance(plant, MIMOPlant) or (recording is not None and recording.channels(launch_dir) > 1)):
        # (a multivariable plant's or record's M, one per output: pipeline.stages.mimo)
        resolved, how = auto_reference_model(OmegaConf.to_container(spec, resolve=True), settings, plant, factory,
                                             recording, launch_dir)
        cfg = cfg.copy()
        with open_dict(cfg):
            cfg.method.reference_model = resolved
        notes.append(f"method.reference_model: auto gives {how}")
        log.info("%s", notes[-1])
    multivariable = isinstance(plant, MIMOPlant) or (recording is not None and recording.channels(launch_dir) > 1)
    if OmegaConf.is_dict(spec) and spec.get("tf") is not None and not multivariable:
        raise ConfigError("method.reference_model.tf", "a matrix M is for a multivariable plant (plant=wood_berry, "
                                                       "quadruple_tank, tf_mimo or a record with r1, u1, y1 …)")
    method = instantiate_group(cfg, "method")
    if not isinstance(method, (OfflineMethod, OnlineMethod)):
        raise ConfigError("method._target_", f"{type(method).__name__} is not a tuning method")
    if isinstance(method, OfflineMethod) and method.requires_step and source is not None and not source.may_be_step:
        raise ConfigError("data", f"{method.name} tunes from step-response data, and data={source.name} is not a "
                                  "step: use data=step (or a recorded step)")
    steps = OmegaConf.select(cfg, "method.prefilter")
    steps = tuple(OmegaConf.to_container(steps, resolve=True) if OmegaConf.is_config(steps) else steps or ())
    solver = None
    if cfg.get("optimiser") is not None:
        solver = instantiate_group(cfg, "optimiser", **_seeded(cfg, "optimiser", streams.optimiser))
    if isinstance(method, OnlineMethod):
        if solver is not None:
            raise ConfigError("optimiser", f"{method.name} tunes online by recursive least squares and takes no "
                                           "optimiser")
        if steps:
            raise ConfigError("method.prefilter", f"{method.name} tunes inside the loop, sample by sample: "
                                                  "prefilter steps do not apply")
        if plant is None:
            raise ConfigError("plant", f"{method.name} tunes online and needs a simulated plant")
    elif solver is None:
        solver = NoSearch()  # fixed parameters only (method=none); anything to search is refused
    elif not isinstance(solver, Solver):
        raise ConfigError("optimiser._target_", f"{type(solver).__name__} is not a solver")
    validation = None
    if settings.validate.reference is not None:
        validation = instantiate_group(cfg, "validate.reference")
    return Components(plant, recording, source, factory, method, solver, steps, streams, validation, tuple(notes))


def auto_reference_model(spec: dict[str, Any], settings: Settings, plant: Plant | None,
                         factory: Callable[..., LinearController], recording: RecordedData | None = None,
                         launch_dir: Path | None = None) -> tuple[dict[str, Any], str]:
    """``reference_model: auto``: the plant's own reference model, else M = 1/(τs + 1)ⁿ scaled to the
    experiment's loop.

    τ comes from the 63 % time of the step response of the plant's linear model in the loop with
    the initial controller (in an open-loop experiment: of the plant alone), or, for recorded data,
    of the recorded loop itself (a periodic record: its mean response to the reference's largest
    edge, which must settle within the edge's stretch; else a step of the record that settles),
    divided by ``speed``. The note returned says which.
    """
    key = "method.reference_model"
    order, speed = auto_settings(spec)
    if recording is not None:
        exp = recording.load(launch_dir)
        t63, loop = _periodic_time_to_63(exp), "the recorded loop's mean response to the reference's largest edge"
        if t63 is None:
            t63, loop = _recorded_time_to_63(exp), "the recorded step response"
        if t63 is None:
            raise ConfigError(key, "auto scales M to the recorded loop's step response, and this data has no step, "
                                   "nor a periodic reference, that settles before the reference moves again: choose "
                                   "a model (reference_model@method.reference_model=unit_second_order) or give num "
                                   "and den")
        return _critically_damped(spec, t63, order, speed, loop)
    assert plant is not None
    if plant.reference_model is not None:
        own = {**plant.reference_model, "discretisation": spec.get("discretisation", "zoh"),
               "inverse": spec.get("inverse", "causal")}
        return own, f"plant {plant.name}'s own reference model (num {own['num']}, den {own['den']})"
    g = plant.linear_model()
    if g is None:
        raise ConfigError(key, f"auto scales M to a linear plant's loop, and plant {plant.name} has neither a "
                               "linear model nor a reference model of its own: choose one "
                               "(reference_model@method.reference_model=unit_second_order) or give num and den")
    loop = "the plant"
    acquire = settings.acquire
    if acquire.loop == "closed":
        if acquire.initial_params is not None:
            controller = make_controller(factory, plant.sample_time)
            c0 = controller.tf(controller.check_theta(acquire.initial_params, key=acquire.initial_params_key))
            require_stabilising(g, c0, acquire.initial_params_key)  # (the real cause, before M's)
            g = DiscreteTF(np.convolve(g.b, c0.b), characteristic_polynomial(g, c0), g.ts)
            loop = "the initial loop"
    else:
        plant.require_open_loop_stable("acquire.loop")
    t63 = time_to_63(g)
    if t63 is None:
        raise ConfigError(key, f"auto: the step response of {loop} does not settle (unstable or integrating): "
                               "give M as num and den")
    return _critically_damped(spec, t63, order, speed, loop)


def auto_settings(spec: dict) -> tuple[int, float]:
    """``order`` and ``speed`` of ``reference_model: auto``, checked."""
    key = "method.reference_model"
    order = checks.whole(spec.get("order", 2), f"{key}.order", 1)
    return order, checks.positive(spec.get("speed", 1.0), f"{key}.speed")


def critically_damped_tau(t63: float, order: int, speed: float) -> float:
    """τ of 1/(τs + 1)ⁿ whose step response reaches 63 % at ``t63 / speed``."""
    from scipy.special import gammaincinv

    return t63 / float(gammaincinv(order, 1 - np.exp(-1))) / speed


def _critically_damped(spec: dict, t63: float, order: int, speed: float, loop: str) -> tuple[dict[str, Any], str]:
    """1/(τs + 1)ⁿ whose step response reaches 63 % at ``t63 / speed``."""
    tau = critically_damped_tau(t63, order, speed)
    den = np.poly1d([tau, 1.0]) ** order
    resolved = {"num": [1.0], "den": [float(c) for c in den.coeffs], "ts": None,
                "discretisation": spec.get("discretisation", "zoh"), "inverse": spec.get("inverse", "causal")}
    return resolved, f"M(s) = 1/({tau:.4g} s + 1)^{order} ({loop}'s 63 % time is {t63:.4g} s, speed {speed:g})"


def _periodic_time_to_63(exp) -> float | None:
    """The 63 % time of a periodic record's response to the largest edge of its reference: the
    periods after the first averaged, read from the edge to the next one; None when r does not
    repeat twice, or the response has not settled (to 1 % of its final value over its last tenth)
    before the reference moves again."""
    r = np.asarray(exp.r, dtype=float)
    p = period_of(r)
    if p is None or exp.n // p < 2:
        return None
    y = exp.average()[1]
    count = exp.n // p
    mean = np.mean([y[k * p:(k + 1) * p] for k in range(1, count)], axis=0)
    jump = np.abs(np.diff(np.concatenate([r[p - 1:p], r[:p]])))
    k = int(np.argmax(jump))
    rr, yy = np.roll(r[:p], -k), np.roll(mean, -k)
    moves = np.flatnonzero(np.abs(np.diff(rr)) > 1e-9 * max(1.0, float(np.abs(rr).max())))
    end = int(moves[0]) + 1 if moves.size else p
    x = (yy[:end] - yy[-1]) / (rr[0] - rr[-1])  # from the level before the edge, per unit step
    tail = x[-max(3, end // 10):]
    final = float(np.mean(tail))
    if final == 0 or np.max(np.abs(tail - final)) > 0.01 * abs(final):
        return None
    hit = np.flatnonzero(x / final >= 1 - np.exp(-1))
    return float(hit[0] * exp.ts) if hit.size else None


def _recorded_time_to_63(exp) -> float | None:
    """The 63 % time of a recorded step response, or of the first step in a record of several that
    settles before the next (None if there is none)."""
    y = exp.average()[1]
    k0 = step_index(exp.r)
    if k0 is None:
        lo, hi, note = step_segment(np.asarray(exp.r, dtype=float), y, exp.ts)
        if "V-Tiger used the step" not in note:
            return None
        exp = exp.with_(r=exp.r[lo:hi], u=exp.u[lo:hi], y=y[lo:hi], u_runs=None, y_runs=None,
                        t=exp.t[lo:hi] - exp.t[lo])
        y = exp.y
        k0 = step_index(exp.r)
        if k0 is None:
            return None
    rest = float(np.mean(y[:k0])) if k0 > 0 else 0.0
    final = float(np.mean(y[-max(3, y.size // 50):]))
    if final == rest:
        return None
    hit = np.flatnonzero((y[k0:] - rest) / (final - rest) >= 1 - np.exp(-1))
    return float(hit[0] * exp.ts) if hit.size else None


def time_to_63(g) -> float | None:
    """The first time the step response of a stable ``g`` reaches 63 % of its final value."""
    if not g.is_stable():
        return None
    final = g.dcgain()
    if not np.isfinite(final) or final == 0:
        return None
    n = 1024
    while n <= 2 ** 21:
        y = g.filter(np.ones(n)) / final
        hit = np.flatnonzero(y >= 1 - np.exp(-1))
        if hit.size:
            return float(hit[0] * g.ts)
        n *= 4
    return None

"""One run end to end: build the configured objects, acquire → prefilter → tune → validate → record.

:func:`run_job` is the body of the Hydra task function. Any error becomes one line naming the config
key or file at fault, ``summary.json`` with ``status: failed``, and an MLflow run marked FAILED.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from omegaconf import DictConfig, OmegaConf

from methods.errors import ConfigError

log = logging.getLogger("pipeline")

GROUPS = ("plant", "data", "controller", "method", "optimiser")


class JobFailed(RuntimeError):
    """Raised (in multirun jobs) after a failure has been recorded."""


def instantiate_group(cfg: DictConfig, group: str, **kwargs: Any) -> Any:
    """``hydra.utils.instantiate`` of one config group, with errors that name ``group.<key>``."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    node = cfg.get(group)
    if node is None:
        raise ConfigError(group, "missing config group")
    if "_target_" not in node:
        raise ConfigError(group, "has no _target_")
    try:
        return instantiate(node, _convert_="all", **kwargs)
    except InstantiationException as err:
        cause = err.__cause__ or err
        while isinstance(cause, InstantiationException) and cause.__cause__ is not None:
            cause = cause.__cause__
        if isinstance(cause, ConfigError):
            raise cause.within(group) from None
        msg = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
        raise ConfigError(group, msg) from None
    except ConfigError as err:
        raise err.within(group) from None


@dataclass
class Components:
    plant: Any
    source: Any
    controller_factory: Any
    method: Any
    optimiser: Any


def build(cfg: DictConfig) -> Components:
    """Instantiate the plant, data source, controller factory, method and optimiser."""
    plant = instantiate_group(cfg, "plant")
    source = instantiate_group(cfg, "data") if getattr(plant, "simulated", True) else None
    factory = instantiate_group(_without(cfg, "controller", "initial_params"), "controller", _partial_=True)
    method = instantiate_group(cfg, "method")
    optimiser = instantiate_group(cfg, "optimiser")
    return Components(plant, source, factory, method, optimiser)


def _without(cfg: DictConfig, group: str, key: str) -> DictConfig:
    """``cfg`` with ``group.key`` removed (a config entry that is not a constructor argument)."""
    node = OmegaConf.masked_copy(cfg, [group])
    if key in node[group]:
        node[group] = OmegaConf.masked_copy(node[group], [k for k in node[group] if k != key])
    return node


def make_controller(factory: Any, ts: float):
    try:
        return factory(ts=ts)
    except ConfigError as err:
        raise err.within("controller") from None
    except TypeError as err:
        raise ConfigError("controller", str(err)) from None


def initial_params_key(cfg: DictConfig) -> str:
    """Where θ0 comes from: ``acquire.initial_params``, else the controller group's ``initial_params``."""
    return "acquire.initial_params" if cfg.acquire.get("initial_params") is not None else "controller.initial_params"


def _initial_theta(cfg: DictConfig, controller) -> np.ndarray | None:
    key = initial_params_key(cfg)
    spec = OmegaConf.select(cfg, key)
    if spec is None:
        return None
    spec = OmegaConf.to_container(spec, resolve=True) if OmegaConf.is_config(spec) else spec
    return controller.check_theta(spec, key=key)


def one_line(err: BaseException) -> str:
    """The one-line message of an error (``key: message`` for config errors)."""
    if isinstance(err, ConfigError):
        return str(err).splitlines()[0]
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def execute(cfg: DictConfig, out_dir: Path, launch_dir: Path, progress=None) -> dict[str, Any]:
    """Run the stages; return what record needs. Raises on any bad input."""
    from pipeline.acquire import acquire
    from pipeline.prefilter import prefilter
    from pipeline.validate import VALIDATION_SEED_OFFSET, validate

    t_start = time.perf_counter()
    comps = build(cfg)
    plant = comps.plant
    seed = int(cfg.seed)
    state: dict[str, Any] = {"plant": plant}

    if getattr(comps.method, "online", False):
        return execute_online(cfg, comps, seed, t_start)

    # acquire
    t0 = time.perf_counter()
    loop = str(cfg.acquire.loop)
    ts = plant.sample_time if plant.simulated else None
    controller = make_controller(comps.controller_factory, ts) if ts else None
    theta0 = _initial_theta(cfg, controller) if controller is not None else None
    exp = acquire(plant, comps.source, controller, theta0, loop=loop, seed=getattr(plant, "seed", seed),
                  instrument=bool(getattr(comps.method, "requires_instrument", False)), base_dir=launch_dir,
                  theta0_key=initial_params_key(cfg), warmup_s=float(cfg.acquire.get("warmup_s", 0.0) or 0.0),
                  repeats=int(cfg.acquire.get("repeats", 1) or 1))
    if controller is None:
        controller = make_controller(comps.controller_factory, exp.ts)
        theta0 = _initial_theta(cfg, controller)
    state.update(raw=exp, controller=controller, theta0=theta0, acquire_time_s=time.perf_counter() - t0)
    log.info("acquire: %d samples at ts=%g s in %.3f s", exp.n, exp.ts, state["acquire_time_s"])

    # prefilter
    steps = cfg.method.get("prefilter")
    steps = OmegaConf.to_container(steps, resolve=True) if OmegaConf.is_config(steps) else steps
    data = prefilter(exp, steps)
    state["data"] = data

    # tune
    x0 = theta0 if theta0 is not None else np.zeros(controller.n_params)
    result = comps.method.tune(data, controller, comps.optimiser, x0, progress=progress)
    state["result"] = result
    log.info("tune: %s in %.3f s, cost %.6g, params %s", comps.method.name, result.tune_time_s, result.cost,
             {k: round(v, 6) for k, v in result.params.items()})

    # validate
    t0 = time.perf_counter()
    m = comps.method.reference_tf(exp.ts)
    reference = None
    vcfg = cfg.get("validate") or {}
    if vcfg.get("reference") is not None and plant.simulated:
        vsource = instantiate_group(vcfg, "reference")
        reference = vsource.generate(exp.ts)[1]
        if reference.size != exp.n:
            raise ConfigError("validate.reference.duration", "must give as many samples as the initial experiment")
    vseed = (getattr(plant, "seed", seed) or 0) + VALIDATION_SEED_OFFSET
    val = validate(plant, exp, result, m, reference=reference, seed=vseed, data=data,
                   warmup_s=float(cfg.acquire.get("warmup_s", 0.0) or 0.0),
                   repeats=int(cfg.validate.get("repeats", 1) or 1) if "validate" in cfg else 1, method=comps.method)
    val.metrics["validate_time_s"] = time.perf_counter() - t0
    val.metrics["acquire_time_s"] = state["acquire_time_s"]
    val.metrics["total_time_s"] = time.perf_counter() - t_start
    state["validation"] = val
    return state


def execute_online(cfg: DictConfig, comps: Components, seed: int, t_start: float) -> dict[str, Any]:
    """Online methods: acquire and tune are one simulation; validate runs the final gains afresh."""
    from pipeline.online import run_online
    from pipeline.validate import VALIDATION_SEED_OFFSET, validate

    plant = comps.plant
    if not plant.simulated:
        raise ConfigError("plant", f"{comps.method.name} tunes online and needs a simulated plant")
    controller = make_controller(comps.controller_factory, plant.sample_time)
    theta0 = _initial_theta(cfg, controller)
    if theta0 is None:
        raise ConfigError("acquire.initial_params", "online tuning needs initial gains")
    exp, result = run_online(plant, comps.source, controller, theta0, comps.method, seed=getattr(plant, "seed", seed))
    log.info("online: %.0f s simulated in %.3f s (%.0fx real time); final gains %s", exp.n * exp.ts,
             result.tune_time_s, result.metrics["realtime_factor"], {k: round(v, 4) for k, v in result.params.items()})
    t0 = time.perf_counter()
    vseed = (getattr(plant, "seed", seed) or 0) + VALIDATION_SEED_OFFSET
    m = comps.method.reference_tf(exp.ts)
    if getattr(comps.method, "feedback_gain", None) is not None:
        # 2-DOF: the final feedforward in the same loop, frozen, in a fresh run
        from pipeline.loop import LoopData
        from pipeline.online import run_frozen
        from pipeline.validate import Validation, effort, tracking_cost

        r, u, y = run_frozen(plant, comps.source, controller, result.theta, comps.method, vseed)
        j, yd = tracking_cost(y, r, m)
        metrics = {"tune_time_s": result.tune_time_s, **result.metrics, **effort(u)}
        if j is not None:
            metrics["J"] = j
        val = Validation(metrics=metrics, loop=LoopData(r=r, u=u, y=y), y_model=yd,
                         notes=["validation: the final feedforward gains frozen in the same 2-DOF loop"])
    else:
        val = validate(plant, exp, result, m, seed=vseed)
    val.metrics["validate_time_s"] = time.perf_counter() - t0
    val.metrics["total_time_s"] = time.perf_counter() - t_start
    return {"plant": plant, "raw": exp, "data": exp, "controller": controller, "theta0": theta0,
            "result": result, "validation": val}


def run_job(cfg: DictConfig) -> dict[str, Any]:
    """The Hydra task: execute, record ``summary.json``, log to MLflow; fail loudly on bad input."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from pipeline import record
    from pipeline.tracking import PARENT_ENV, Tracker, flatten, prepare

    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    launch_dir = Path(hc.runtime.cwd)
    multirun = hc.mode == RunMode.MULTIRUN
    choices = {k: v for k, v in hc.runtime.choices.items() if not k.startswith("hydra")}
    seed = int(cfg.get("seed", 0))

    tracker = None
    tracking = OmegaConf.to_container(cfg.get("tracking") or {}, resolve=True)
    if tracking.get("enabled", True):
        try:
            uri, exp_id = prepare(tracking, launch_dir)
            run_name = f"{choices.get('method')}|{choices.get('plant')}|{choices.get('data')}|seed={seed}"
            tags = {f"choice.{k}": v for k, v in choices.items() if v is not None}
            tags["job.output_dir"] = str(out_dir)
            tracker = Tracker(uri, exp_id, run_name, tags, parent_run_id=os.environ.get(PARENT_ENV) if multirun else None)
        except Exception as err:  # noqa: BLE001 - tracking must never lose the result
            log.warning("MLflow tracking unavailable (%s): results are in %s only", one_line(err), out_dir)
            tracker = None

    def progress(step: int, best: float) -> None:
        if tracker is not None:
            tracker.step_metric("best_cost", best, step)

    state: dict[str, Any] = {}
    error: str | None = None
    try:
        state = execute(cfg, out_dir, launch_dir, progress=progress)
    except Exception as err:  # noqa: BLE001 - every failure is recorded, then reported
        error = one_line(err)
        log.error("run failed: %s", error)
        log.debug("%s", traceback.format_exc())
        state = getattr(err, "state", state)

    result = state.get("result")
    val = state.get("validation")
    initial = {}
    try:
        if state.get("controller") is not None and state.get("theta0") is not None:
            initial = state["controller"].named(state["theta0"])
        else:
            spec = cfg.acquire.get("initial_params") or cfg.controller.get("initial_params")
            if spec is not None:
                initial = {k: float(v) for k, v in OmegaConf.to_container(spec, resolve=True).items()}
    except Exception:  # noqa: BLE001
        initial = {}
    doc = record.summary("failed" if error else "ok", error, choices, seed,
                         params=result.params if result is not None and not error else None,
                         initial_params=initial, metrics=val.metrics if val is not None and not error else None,
                         mlflow_run_id=tracker.run_id if tracker else None,
                         notes=(val.notes if val is not None else []))
    files = write_outputs(out_dir, state, doc, error)

    if tracker is not None:
        try:
            tracker.log_params(flatten(OmegaConf.to_container(cfg, resolve=True)))
            if doc["metrics"]:
                tracker.log_metrics(doc["metrics"])
            tracker.log_metrics({f"param.{k}": v for k, v in doc["params"].items()})
            steps = (result.extras.get("step_metrics") if result is not None else None) or {}
            for key, values in steps.items():  # online methods: SSE per period, gains over time
                for i, v in enumerate(values):
                    tracker.step_metric(key, v, i)
            tracker.flush()
            tracker.set_tags({"status": doc["status"], **({"error": error} if error else {})})
            hydra_dir = out_dir / ".hydra"
            log_file = out_dir / f"{hc.job.name}.log"
            tracker.log_artifacts([*files, hydra_dir, log_file], out_dir)
            tracker.finish(ok=error is None)
        except Exception as err:  # noqa: BLE001
            log.warning("MLflow logging failed (%s); the results are in %s", one_line(err), out_dir)
    if error:
        if multirun:
            return doc
        import sys

        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(1)
    log.info("summary: %s", {k: round(v, 6) for k, v in doc["metrics"].items()})
    return doc


def _headline(metrics: Mapping[str, float]) -> str:
    """J when the method has a reference model, else the step figures."""
    if "J" in metrics:
        return f"J = {metrics['J']:.4g}"
    if "settling_time_s" in metrics:
        return f"settling {metrics['settling_time_s']:.3g} s, overshoot {metrics.get('overshoot_pct', float('nan')):.3g} %"
    return ""


def write_outputs(out_dir: Path, state: Mapping[str, Any], doc: Mapping[str, Any], error: str | None) -> list[Path]:
    """summary.json first (so a finished result is never lost), then data, controller and plots."""
    from pipeline import record

    out_dir.mkdir(parents=True, exist_ok=True)
    files = [record.write_json(out_dir / record.SUMMARY, doc)]
    try:
        exp = state.get("raw")
        if exp is not None:
            files.append(record.write_csv(out_dir / "experiment.csv", exp.to_frame()))
            u0, y0 = exp.average()  # the initial data as the method saw it
            runs = "" if exp.y_runs is None else f" (average of {exp.y_runs.shape[0]} runs)"
            files.append(record.plot_experiment(out_dir / "experiment.png", exp.t, exp.r, u0, y0,
                                                f"initial experiment: {exp.meta.get('plant')}{runs}"))
        result = state.get("result")
        if result is not None and not error:
            files.append(record.write_json(out_dir / "controller.json", result.to_dict()))
            if "gains" in result.extras:
                files.append(record.plot_online(out_dir / "online.png", exp.t, result.extras["gains"],
                                                result.names, result.extras["sse_periods"],
                                                float(exp.n * exp.ts) / max(len(result.extras["sse_periods"]), 1),
                                                f"{result.method}: gains and SSE per period"))
                files.append(record.write_csv(out_dir / "gains.csv", {"t": exp.t, **{
                    n: result.extras["gains"][:, i] for i, n in enumerate(result.names)}}))
            else:
                conv = record.plot_convergence(out_dir / "convergence.png", result.history, f"{result.method}: best cost")
                if conv is not None:
                    files.append(conv)
        val = state.get("validation")
        if val is not None and val.loop is not None and not error:
            u0, y0 = exp.average()
            cols = {"t": exp.t, "r": val.loop.r, "u": val.loop.u, "y": val.loop.y}
            noisy = val.loop.y_true is not None and np.any(val.loop.y_true != val.loop.y)
            if noisy:
                cols["y_true"] = val.loop.y_true
            if val.y_model is not None:
                cols["y_model"] = val.y_model
            if val.y_virtual is not None:
                cols["y_virtual"] = val.y_virtual
            files.append(record.write_csv(out_dir / "validation.csv", cols))
            files.append(record.plot_validation(out_dir / "validation.png", exp.t, val.loop.r, val.loop.y, val.loop.u,
                                                val.y_model, y0=y0, u0=u0,
                                                y_true=val.loop.y_true if noisy else None, y_virtual=val.y_virtual,
                                                title=f"{doc['method']} on {doc['plant']}: {_headline(doc['metrics'])}"))
    except Exception as err:  # noqa: BLE001 - artifacts are extras; the summary is already safe
        log.warning("could not write all artifacts: %s", one_line(err))
    return files

"""The stages of a run on a multivariable plant: acquire → tune (multivariable VRFT) → validate.

* **acquire**: a random data source (PRBS, white noise) drives every input at once, each from its
  own stream (the inputs uncorrelated); a deterministic one (step, square wave, sinusoid) drives
  one input at a time, one experiment per input, one after another. Open loop unless initial gains
  (``acquire.initial_params``, named ``KP_11`` …) are given; then the references are the signals
  and the initial controller closes the loop. Said in the run's notes.
* **tune**: the method's multivariable form (:meth:`methods.base.Method.multivariable`:
  ``method=vrft`` gives :class:`methods.vrft_mimo.MultivariableVRFT`) with its M (``auto``: one
  per output, from the plant's own diagonal element, see :func:`reference_models`). The other
  methods are single-input single-output and are refused, naming ``method``.
* **validate**: the tuned loop on the plant's model: closed-loop poles, the step-response matrix
  and its figures (:func:`methods.core.mimo_loop.loop_figures`), and J per output, J = Σ_i J_i, on
  a noise-free run stepping each reference in turn (J0 likewise for the initial controller).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from methods.core.errors import ConfigError
from methods.core.mimo import MIMOController, MIMOExperiment, TransferMatrix
from methods.core.mimo_loop import loop_figures, loop_poles, simulate_loop, step_matrix, tracking_cost
from methods.core.transfer import DiscreteTF, tf_from_config
from pipeline.config.compose import auto_settings, critically_damped_tau, time_to_63
from plants.mimo import MIMOPlant

__all__ = ["MIMORun", "execute_mimo", "execute_mimo_recorded", "reference_models"]


@dataclass
class MIMORun:
    """What the stages of a multivariable run produced (no validation for recorded data)."""

    raw: MIMOExperiment
    controller: MIMOController
    models: tuple[DiscreteTF, ...]
    theta: np.ndarray
    theta0: np.ndarray | None
    validation: MIMOExperiment | None
    target: np.ndarray | None
    step: np.ndarray | None
    metrics: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def params(self) -> dict[str, float]:
        return self.controller.named(self.theta)


def execute_mimo(plant: MIMOPlant, source: Any, factory: Any, method: Any, solver: Any, settings: Any,
                 streams: Any) -> MIMORun:
    """Acquire, tune and validate on a multivariable plant (see the module doc)."""
    t_start = time.perf_counter()
    said_models: list[str] = []

    def resolve(spec: Any) -> tuple[DiscreteTF, ...] | TransferMatrix:
        models, how = reference_models(spec, plant)
        said_models.append(how)
        return models

    vrft = method.multivariable(resolve)  # (a method that cannot is refused here, naming method)
    controller = make_mimo_controller(factory, plant.sample_time, plant.n, plant.name)
    acq = settings.acquire
    theta0 = None
    if acq.initial_params is not None:
        theta0 = controller.check_theta(acq.initial_params, acq.initial_params_key)
    notes = ([time_unit_note(plant.time_unit)] if plant.time_unit != "s" else []) + said_models
    raw, said = acquire_mimo(plant, source, controller, theta0, streams, instrument=vrft.instrument == "repeat")
    notes.append(said)
    theta, metrics = tune_mimo(vrft, raw, controller, theta0, solver)
    horizon = raw.n if source_is_random(source) else raw.n // plant.n
    val, target, step, figures = validate_mimo(plant, controller, theta, vrft.reference_output, horizon)
    metrics.update(figures)
    if figures.get("closed_loop_stable") == 1.0:
        metrics.update(costs("J", val.y, target))
        if theta0 is not None:
            y0, _ = simulate_loop(plant.model, controller.matrix(theta0), val.r)
            if np.all(np.isfinite(y0)):
                metrics.update(costs("J0", y0, target))
    metrics["total_time_s"] = time.perf_counter() - t_start
    return MIMORun(raw, controller, vrft.models_tf, theta, theta0, val, target, step, metrics, notes)


def costs(name: str, y: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """``name_i`` = Σ (yᵢ − (M r)ᵢ)² per output and ``name``, their sum."""
    per = tracking_cost(y, target)
    return {**{f"{name}_{i + 1}": float(c) for i, c in enumerate(per)}, name: float(np.sum(per))}


def tune_mimo(vrft: Any, data: MIMOExperiment, controller: MIMOController, theta0: np.ndarray | None,
              solver: Any) -> tuple[np.ndarray, dict[str, float]]:
    """θ from the solver on the method's one regression (least squares, or CMA-ES / PSO in bounds),
    with J_V, the time it took and the evaluations; ``vrft`` is the method's multivariable form
    (:meth:`methods.base.Method.multivariable`)."""
    t0 = time.perf_counter()
    problem = vrft.problem(data, controller, theta0)
    solution = solver.solve(problem)
    theta = np.asarray(solution.x, dtype=float)
    return theta, {"J_V": vrft.criterion(problem, theta, data.n), "tune_time_s": time.perf_counter() - t0,
                   "n_evals": float(solution.n_evals)}


#: How a run's notes state a time unit other than seconds (read back by :func:`time_unit_of`).
TIME_UNIT_NOTE = "times are in {}, the plant's time unit (the sampling time, the settling and rise times)"


def time_unit_note(unit: str) -> str:
    return TIME_UNIT_NOTE.format(unit)


def time_unit_of(notes: list[str] | None) -> str:
    """The time unit a run's notes state (:data:`TIME_UNIT_NOTE`), seconds if none."""
    head, _, tail = TIME_UNIT_NOTE.partition("{}")
    for note in notes or []:
        if note.startswith(head) and note.endswith(tail):
            return note[len(head):len(note) - len(tail)]
    return "s"


def make_mimo_controller(factory: Any, ts: float, n: int, name: str) -> MIMOController:
    """The controller group's n × n controller, refusing a single-loop one (naming ``controller``)."""
    refusal = ConfigError("controller", f"plant {name} is {n} × {n}: choose controller=pi_diagonal, pid_diagonal, "
                                        "pi_full or pid_full")
    try:
        controller = factory(ts=ts, n=n)
    except TypeError:
        raise refusal from None
    if not isinstance(controller, MIMOController):
        raise refusal
    return controller


def execute_mimo_recorded(recording: Any, launch_dir: Any, factory: Any, method: Any, solver: Any,
                          settings: Any) -> MIMORun:
    """Tune from a recorded multivariable experiment (``plant=recorded`` with columns r1…, u1…, y1…).

    There is no simulator and no data-based prediction of a multivariable loop yet: the run gives
    the gains and J_V, and its verdict says that nothing validates them."""
    t_start = time.perf_counter()
    data = recording.load(launch_dir)
    key = str(data.meta["source"])

    def resolve(spec: Any) -> tuple[DiscreteTF, ...] | TransferMatrix:
        spec = dict(spec)
        if spec.get("tf") is not None:
            return full_model(spec, data.ts, data.channels)
        if spec.get("auto") and spec.get("num") is None and spec.get("den") is None:
            raise ConfigError("method.reference_model", "auto scales M to a multivariable plant's own elements, and "
                                                        "recorded data has no model: give num and den (every "
                                                        "output's M)")
        m = tf_from_config(spec, data.ts, key="method.reference_model")
        return tuple(m for _ in range(data.channels))

    vrft = method.multivariable(resolve)
    controller = make_mimo_controller(factory, data.ts, data.channels, recording.name)
    if vrft.instrument == "repeat" and data.y_iv is None:
        raise ConfigError(key, "method.instrument=repeat needs the columns y_iv1 … in the data file")
    gains, gains_key = recording.initial_gains(launch_dir)
    acq = settings.acquire
    if gains is None and acq.initial_params is not None:
        gains, gains_key = acq.initial_params, acq.initial_params_key
    theta0 = None if gains is None else controller.check_theta(gains, gains_key)
    theta, metrics = tune_mimo(vrft, data, controller, theta0, solver)
    metrics["total_time_s"] = time.perf_counter() - t_start
    notes = [f"recorded {data.channels} × {data.channels} data ({data.n} samples, {data.meta['loop']} loop): no "
             "simulator and no prediction of a multivariable loop, so the tuned loop is not validated"]
    return MIMORun(data, controller, vrft.models_tf, theta, theta0, None, None, None, metrics, notes)


def source_is_random(source: Any) -> bool:
    return dataclasses.is_dataclass(source) and "seed" in {f.name for f in dataclasses.fields(source)}


def acquire_mimo(plant: MIMOPlant, source: Any, controller: MIMOController, theta0: np.ndarray | None,
                 streams: Any, instrument: bool = False) -> tuple[MIMOExperiment, str]:
    """The experiment (see the module doc) and the sentence that says how it was taken; with
    ``instrument``, a second one with the same signals and independent noise (``y_iv``)."""
    n, ts = plant.n, plant.sample_time
    if source_is_random(source):
        seed = source.seed if isinstance(source.seed, np.random.SeedSequence) else np.random.SeedSequence(source.seed)
        columns = [dataclasses.replace(source, seed=s).generate(ts)[1] for s in seed.spawn(n)]
        signal = np.column_stack(columns)
        how = f"{n} uncorrelated {source.name} signals, one per input from its own stream, applied together"
    else:
        one = source.generate(ts)[1]
        signal = np.zeros((one.size * n, n))
        for j in range(n):
            signal[j * one.size:(j + 1) * one.size, j] = one
        how = f"one {source.name} experiment per input, one after another ({one.size} samples each)"
    twice = " (twice, with independent noise: the instruments)" if instrument else ""
    if theta0 is None:
        y = plant.open_loop(signal, streams.acquisition())
        y_iv = plant.open_loop(signal, streams.instrument()) if instrument else None
        data = MIMOExperiment(ts, r=signal, u=signal, y=y, meta={"loop": "open", "source": "data",
                                                                 "time_unit": plant.time_unit}, y_iv=y_iv)
        return data, f"the experiment: open loop (no initial gains in acquire.initial_params), {how}{twice}"
    c0 = controller.matrix(theta0)
    y, u = plant.closed_loop(c0, signal, streams.acquisition())
    if not np.all(np.isfinite(y)) or np.max(np.abs(y)) > 1e12:
        raise ConfigError("acquire.initial_params", "the initial controller does not stabilise the plant")
    y_iv = plant.closed_loop(c0, signal, streams.instrument())[0] if instrument else None
    data = MIMOExperiment(ts, r=signal, u=u, y=y, meta={"loop": "closed", "source": "data",
                                                        "time_unit": plant.time_unit}, y_iv=y_iv)
    return data, f"the experiment: closed loop with the initial gains, the references {how}{twice}"


def reference_models(spec: Any, plant: MIMOPlant) -> tuple[tuple[DiscreteTF, ...] | TransferMatrix, str]:
    """M₁ … Mₙ (or a full M, ``tf``: rows of transfer functions) and the sentence that says how.

    ``auto``: Mᵢ = z^{-(dᵢ − 1)}/(τᵢs + 1)^order sampled by ZOH, with dᵢ the delay of the plant's
    diagonal element Gᵢᵢ (samples, the hold's included) and τᵢ from the 63 % time of Gᵢᵢ's step
    response (after its delay) divided by ``speed``, as ``auto`` scales a single loop's M; a given
    M (num, den) is every output's."""
    spec = dict(spec)
    ts = plant.sample_time
    if spec.get("tf") is not None:
        full = full_model(spec, ts, plant.n)
        return full, f"method.reference_model.tf: the given full {plant.n} × {plant.n} M"
    if not (spec.get("auto") and spec.get("num") is None and spec.get("den") is None):
        m = tf_from_config(spec, ts, key="method.reference_model")
        return tuple(m for _ in range(plant.n)), f"method.reference_model: the given M on each of the {plant.n} outputs"
    order, speed = auto_settings(spec)
    models, parts = [], []
    for i in range(plant.n):
        g = plant.model.rows[i][i]
        t63 = None if g is None else time_to_63(g)
        if g is None or t63 is None:
            raise ConfigError("method.reference_model", f"auto scales M to the plant's diagonal element "
                                                        f"G{i + 1}{i + 1}, which is zero, unstable or does not "
                                                        "settle here: give num and den")
        d = g.relative_degree
        tau = critically_damped_tau(t63 - (d - 1) * ts, order, speed)  # (the 63 % time after the delay)
        den = np.poly1d([tau, 1.0]) ** order
        m = tf_from_config({"num": [1.0], "den": den.coeffs.tolist()}, ts, key="method.reference_model")
        models.append(DiscreteTF(np.concatenate([np.zeros(max(d - 1, 0)), m.b]), m.a, ts))
        parts.append(f"M{i + 1}(s) = e^(-{(d - 1) * ts:g} s)/({tau:.4g} s + 1)^{order}")
    return tuple(models), ("method.reference_model: auto gives " + ", ".join(parts)
                           + f" (each loop's delay, and its 63 % time divided by speed {speed:g})")


def full_model(spec: dict, ts: float, n: int) -> TransferMatrix:
    """A full M from ``method.reference_model.tf``, n × n."""
    full = TransferMatrix.from_config(spec["tf"], ts, key="method.reference_model.tf",
                                      discretisation=spec.get("discretisation") or "zoh")
    if full.shape != (n, n):
        raise ConfigError("method.reference_model.tf", f"expected {n} × {n} for this plant, got {full.shape[0]} × "
                                                       f"{full.shape[1]}")
    return full


def validate_mimo(plant: MIMOPlant, controller: MIMOController, theta: np.ndarray, reference_output: Any,
                  horizon: int) -> tuple[MIMOExperiment, np.ndarray, np.ndarray, dict[str, float]]:
    """The noise-free validation run (each reference stepped in turn for ``horizon`` samples), M r on
    it, the step-response matrix and the loop's figures."""
    n, ts = plant.n, plant.sample_time
    c = controller.matrix(theta)
    stable = bool(np.max(np.abs(loop_poles(plant.model, c)), initial=0.0) < 1.0)
    step = step_matrix(plant.model, c, horizon) if stable else np.full((horizon, n, n), np.nan)
    figures = loop_figures(plant.model, c, horizon, step=step)  # (an unstable loop's: its poles only)
    r = np.zeros((horizon * n, n))
    for j in range(n):
        r[j * horizon:, j] = 1.0  # (reference j steps at the start of segment j and stays)
    target = reference_output(r)  # M r
    y, u = simulate_loop(plant.model, c, r) if stable else (np.full_like(r, np.nan), np.full_like(r, np.nan))
    return MIMOExperiment(ts, r=r, u=np.nan_to_num(u), y=np.nan_to_num(y), meta={"validation": True}), target, step, \
        figures

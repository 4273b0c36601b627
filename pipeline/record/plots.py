"""The figures of a run (PNG, matplotlib's Agg backend): the initial experiment, the validation
run, the solver's convergence and an online run's gains and errors.

Every axis carries the plant's units; the titles carry the tuned gains and J0 → J; a step
experiment's time axis is zoomed to its transient; load intervals are shaded and the actuator's
limits drawn; legends sit outside the data.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from methods.core.results import Prediction
from pipeline.data.files import atomic
from pipeline.record.console import headline
from pipeline.stages.prediction import prediction_notes
from pipeline.stages.state import JobState

LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 8, "frameon": False}


def pyplot():
    """matplotlib's pyplot on the Agg backend (imported only by a run that draws)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _figure(rows: int):
    plt = pyplot()
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.7 * rows), sharex=True, squeeze=False)
    return plt, fig, axes[:, 0]


def save(plt, fig, path: Path) -> Path:
    """Save atomically (:func:`~pipeline.data.files.atomic`): a full disk leaves no half figure."""
    try:
        with atomic(path) as tmp:
            fig.tight_layout()
            fig.savefig(tmp, dpi=72, format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return path


def _unit(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def _decorate(ax: Sequence[Any], shaded: Sequence[tuple[float, float, str]], limits: tuple[float, float] | None,
              t_max: float | None) -> None:
    """Shade intervals (a load switched on), draw the actuator's limits on the input axis, zoom."""
    for i, (t0, t1, label) in enumerate(shaded):
        for a in ax:
            a.axvspan(t0, t1, color="tab:orange", alpha=0.12, lw=0, label=label if (a is ax[0] and i == 0) else None)
    if limits is not None:
        for v in limits:
            ax[-1].axhline(v, color="tab:red", ls=":", lw=0.8)
    if t_max is not None:
        ax[0].set_xlim(0.0, t_max)


def _robust_limits(a: Any, *signals: np.ndarray) -> None:
    """Keep a single-sample kick (a derivative's first sample) from flattening the rest of the axis."""
    x = np.concatenate([np.asarray(v, dtype=float).ravel() for v in signals if v is not None])
    x = x[np.isfinite(x)]
    if x.size < 10:
        return
    lo, hi = np.percentile(x, [0.5, 99.5])
    if hi - lo <= 0 or (x.max() - x.min()) < 3 * (hi - lo):
        return
    pad = 0.15 * (hi - lo)
    a.set_ylim(lo - pad, hi + pad)
    a.text(0.99, 0.02, f"peaks {x.min():.3g} … {x.max():.3g} off the axis", transform=a.transAxes, ha="right",
           va="bottom", fontsize=7, color="0.4")


def criterion_label(criterion: str) -> str:
    """``J_V`` of ``J_V = mean((L u - C L e_bar)^2)`` ("cost" when the method names none)."""
    return criterion.split("=")[0].strip() or "cost"


def gains_title(doc: Mapping[str, Any]) -> str:
    """``KP 0.160 (0.6), KI 0.125 (0.382), …`` (tuned, initial in brackets)."""
    init = doc.get("initial_params") or {}
    return ", ".join(f"{k} {v:.4g}" + (f" ({init[k]:.4g})" if k in init else "")
                     for k, v in (doc.get("params") or {}).items())


def transient_end(doc: Mapping[str, Any], step_start: float, t_end: float) -> float | None:
    """Where a step experiment's plot ends: 2.5 × the longest settling time after the step."""
    m = doc.get("metrics") or {}
    times = [m[k] for k in ("settling_time_s", "initial_settling_time_s", "virtual_settling_time_s",
                            "predicted_settling_time_s") if k in m and np.isfinite(m[k])]
    if not times:
        return None
    return float(min(t_end, step_start + 2.5 * max(times) + 0.05 * t_end))


def figures(out_dir: Path, job: JobState, doc: Mapping[str, Any]) -> list[Path]:
    """Every figure of a run that the job has the data for."""
    exp, result, val = job.raw, job.result, job.validation
    y_unit, u_unit = job.units
    out: list[Path] = []
    if exp is None:
        return out
    t_end = float(exp.t[-1])
    shaded = [(a, min(b, t_end), label) for a, b, label in job.shaded if a < t_end]
    t_max = transient_end(doc, float(exp.meta.get("step_start", 0.0)), float(exp.t[-1])) \
        if exp.meta.get("is_step") else None
    u0, y0 = exp.average()
    runs = "" if exp.y_runs is None else f" (average of {exp.y_runs.shape[0]} runs)"
    what = "online run (the gains adapted inside the loop)" if exp.meta.get("online") else "initial experiment"
    out.append(plot_experiment(out_dir / "experiment.png", exp.t, exp.r, u0, y0,
                               f"{what}: {exp.meta.get('plant')}{runs}", y_unit, u_unit, shaded, job.input_range,
                               t_max))
    if result is None or doc.get("status") != "ok":
        return out
    if result.trace is not None:
        out.append(plot_online(out_dir / "online.png", exp.t, result.trace, result.names, f"{result.method}: "
                               f"gains and SSE per period ({gains_title(doc)})", shaded))
    else:
        conv = plot_convergence(out_dir / "convergence.png", result.history, result.criterion,
                                f"{result.method}: best {criterion_label(result.criterion)} per iteration")
        if conv is not None:
            out.append(conv)
    if val is not None and val.loop is not None:
        loop = val.loop
        noisy = loop.y_true is not None and np.any(loop.y_true != loop.y)
        title = f"{doc['method']} on {doc['plant']}: {headline(doc.get('metrics') or {})}\n{gains_title(doc)}"
        out.append(plot_validation(out_dir / "validation.png", exp.t, loop.r, loop.y, loop.u, val.y_model, y0=y0, u0=u0,
                                   y_true=loop.y_true if noisy else None, y_virtual=val.y_virtual, title=title,
                                   y_unit=y_unit, u_unit=u_unit, shaded=shaded, limits=job.input_range,
                                   t_max=t_max))
    check = None if val is None else val.check
    if check is not None and check.prediction is not None and check.prediction.step_y is not None:
        out.append(plot_prediction(out_dir / "prediction.png", exp.ts, check.prediction, check.true_y,
                                   f"{doc['method']} on {doc['plant']}: the tuned loop predicted from the data"
                                   + (" and the simulator's truth" if check.true_y is not None else ""), y_unit))
    return out


def plot_prediction(path: Path, ts: float, pred: Prediction, true_y: np.ndarray | None, title: str = "",
                    y_unit: str = "") -> Path:
    """The predicted unit-step response of the tuned loop (with its figures and bands) and the truth."""
    plt, fig, ax = _figure(2 if pred.step_u is not None else 1)
    t = np.arange(pred.step_y.size) * ts
    ax[0].plot(t, np.ones_like(t), "k--", lw=0.8, label="unit step")
    ax[0].plot(t, pred.step_y, lw=1.4, color="tab:blue", label="predicted from the data")
    if true_y is not None:
        ax[0].plot(t[: true_y.size], true_y[: t.size], lw=1.0, color="tab:green", ls="-.", label="true (simulator)")
    for k, style in (("overshoot_pct", "tab:blue"),):
        if k in pred.bands:
            lo, hi = pred.bands[k]
            ax[0].axhspan(1 + lo / 100, 1 + hi / 100, color=style, alpha=0.12, lw=0, label="overshoot band")
    if "settling_time_s" in pred.bands:
        lo, hi = pred.bands["settling_time_s"]
        ax[0].axvspan(lo, hi, color="tab:orange", alpha=0.2, lw=0, label="settling band (2 %)")
    ax[0].set_ylabel(_unit("output per unit step", y_unit))
    if pred.step_u is not None:
        ax[1].plot(t, pred.step_u, lw=1.0, color="tab:red", label="predicted input")
        ax[1].set_ylabel("input per unit step")
        _robust_limits(ax[1], pred.step_u)
    ax[-1].set_xlabel("time after the step [s]")
    for a in ax:
        a.legend(**LEGEND)
    ax[0].set_title("\n".join([title, *textwrap.wrap(prediction_notes(pred)[0].split(" — ")[0], 110)]), fontsize=9)
    return save(plt, fig, path)


def plot_experiment(path: Path, t, r, u, y, title: str, y_unit: str = "", u_unit: str = "",
                    shaded: Sequence[tuple[float, float, str]] = (), limits: tuple[float, float] | None = None,
                    t_max: float | None = None) -> Path:
    """Initial experiment: r and y0 above, u0 below."""
    plt, fig, ax = _figure(2)
    ax[0].plot(t, r, "k--", lw=1, label="r")
    ax[0].plot(t, y, lw=1.2, label="y0")
    ax[0].set_ylabel(_unit("output", y_unit))
    ax[1].plot(t, u, lw=1.0, color="tab:red", label="u0")
    ax[1].set_ylabel(_unit("input", u_unit))
    ax[1].set_xlabel("time [s]")
    _robust_limits(ax[1], u)
    _decorate(ax, shaded, limits, t_max)
    for a in ax:
        a.legend(**LEGEND)
    ax[0].set_title(title, fontsize=10)
    return save(plt, fig, path)


def plot_validation(path: Path, t, r, y, u, y_model, y0=None, u0=None, title: str = "", y_true=None,
                    y_virtual=None, y_unit: str = "", u_unit: str = "", shaded: Sequence[tuple[float, float, str]] = (),
                    limits: tuple[float, float] | None = None, t_max: float | None = None) -> Path:
    """Validation: y against M·r (and the initial y0, the noise-free y, the virtual prediction), and u."""
    plt, fig, ax = _figure(2)
    if y_model is not None:
        ax[0].plot(t, y_model, "k--", lw=1.2, label="M r (target)")
    else:
        ax[0].plot(t, r, "k--", lw=1, label="r")
    if y0 is not None:
        ax[0].plot(t, y0, lw=0.9, alpha=0.6, color="tab:gray", label="y0 (initial)")
    ax[0].plot(t, y, lw=1.2, color="tab:blue", label="y (tuned)")
    if y_true is not None:
        ax[0].plot(t, y_true, lw=1.0, color="tab:green", label="y without noise (tuned)")
    if y_virtual is not None:
        ax[0].plot(t, y_virtual, "k:", lw=1.4, label="virtual y (predicted from the data)")
    ax[0].set_ylabel(_unit("output", y_unit))
    if u0 is not None:
        ax[1].plot(t, u0, lw=0.9, alpha=0.6, color="tab:gray", label="u0 (initial)")
    ax[1].plot(t, u, lw=1.0, color="tab:red", label="u (tuned)")
    ax[1].set_ylabel(_unit("input", u_unit))
    ax[1].set_xlabel("time [s]")
    _robust_limits(ax[1], u, u0)
    _decorate(ax, shaded, limits, t_max)
    for a in ax:
        a.legend(**LEGEND)
    ax[0].set_title(title, fontsize=10)
    return save(plt, fig, path)


def plot_convergence(path: Path, history: np.ndarray, criterion: str = "cost", title: str = "") -> Path | None:
    """The best value of the method's criterion per solver iteration."""
    if history is None or np.size(history) < 2:
        return None
    plt, fig, ax = _figure(1)
    h = np.asarray(history, dtype=float)
    if np.all(h > 0):
        ax[0].semilogy(np.arange(1, h.size + 1), h)
    else:
        ax[0].plot(np.arange(1, h.size + 1), h)
    ax[0].set_xlabel("iteration")
    ax[0].set_ylabel(f"best {criterion}", fontsize=8)
    ax[0].set_title(title, fontsize=10)
    return save(plt, fig, path)


def plot_online(path: Path, t, trace, names, title: str = "", shaded: Sequence[tuple[float, float, str]] = ()) -> Path:
    """Online tuning: the implemented gains over time and the SSE per period, the online loop beside
    the same loop with its gains frozen at θ(0) (the FRIT-RLS paper's Figs 6–11)."""
    plt, fig, ax = _figure(2)
    gains = np.asarray(trace.gains)
    for i, name in enumerate(names):
        ax[0].plot(t[: gains.shape[0]], gains[:, i], lw=1.1, label=name)
    ax[0].set_ylabel("gains")
    ax[0].set_title(title, fontsize=10)
    sse, period = np.asarray(trace.sse_periods), trace.period_s
    centers = (np.arange(sse.size) + 0.5) * period
    width = 0.4 * period
    ax[1].bar(centers - width / 2, sse, width=width, color="tab:purple", label="online")
    if trace.sse_frozen is not None:
        ax[1].bar(centers + width / 2, trace.sse_frozen, width=width, color="tab:gray", label="gains frozen at θ(0)")
    ax[1].set_yscale("log")
    ax[1].set_ylabel(f"Σ(y − M r)² per {period:g} s")
    ax[1].set_xlabel("time [s]")
    _decorate(ax, shaded, None, None)
    for a in ax:
        a.legend(**LEGEND)
    return save(plt, fig, path)


#: Bar colours of a sweep's figure, by verdict.
VERDICT_COLOURS = {"improved": "tab:green", "no_better": "tab:orange", "suspect": "tab:purple", "unstable": "tab:red"}


def plot_sweep(path: Path, rows: Sequence[tuple[str, float, str]], metric: str, title: str = "") -> Path | None:
    """A sweep's jobs side by side: one bar of ``metric`` per job (name, value, verdict), lowest
    first, coloured by verdict; a logarithmic axis where the values span more than two decades."""
    if not rows:
        return None
    rows = sorted(rows, key=lambda r: r[1])
    plt, fig, _ = _figure(1)
    fig.set_size_inches(10, 1.2 + 0.28 * len(rows))
    ax = fig.axes[0]
    values = np.array([v for _, v, _ in rows])
    ax.barh(range(len(rows)), values, color=[VERDICT_COLOURS.get(v, "tab:gray") for _, _, v in rows])
    ax.set_yticks(range(len(rows)), [name for name, _, _ in rows], fontsize=8)
    ax.invert_yaxis()
    positive = values[values > 0]
    if positive.size and positive.max() > 100 * positive.min():
        ax.set_xscale("log")
    ax.set_xlabel(f"{metric} (lower is better)")
    from matplotlib.patches import Patch

    shown = [v for v in VERDICT_COLOURS if any(r[2] == v for r in rows)]
    ax.legend(handles=[Patch(color=VERDICT_COLOURS[v], label=v) for v in shown], **LEGEND)
    ax.set_title(title or f"{metric} of each job", fontsize=10)
    return save(plt, fig, path)

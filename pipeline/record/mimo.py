"""The files of a multivariable plant's run: ``experiment.csv`` (columns t, r1…rn, u1…un, y1…yn),
``controller.json`` (every element's gains and transfer function), ``validation.csv`` and the
figures ``experiment.png`` and ``step_matrix.png`` (the n × n step responses of the tuned loop,
beside M on the diagonal). Each file is complete or absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from methods.core.errors import one_line
from methods.core.mimo import MIMOExperiment
from pipeline.data.files import write_csv
from pipeline.data.recorded import sidecar, sidecar_path
from pipeline.record.artifacts import SUMMARY, write_json
from pipeline.record.plots import pyplot, save
from pipeline.stages.mimo import MIMORun


def columns(exp: MIMOExperiment) -> dict[str, np.ndarray]:
    """t, r1…rn, u1…un, y1…yn."""
    out: dict[str, np.ndarray] = {"t": exp.t}
    for name, x in (("r", exp.r), ("u", exp.u), ("y", exp.y)):
        out.update({f"{name}{i + 1}": x[:, i] for i in range(exp.channels)})
    return out


def controller_doc(run: MIMORun) -> dict:
    """The tuned controller: its gains by name and each element C_ij as a transfer function."""
    c = run.controller.matrix(run.theta)
    return {"kind": "mimo", "n": run.controller.n, "full": run.controller.full, "params": run.params,
            "elements": {f"C{i + 1}{j + 1}": el.to_dict() for i, row in enumerate(c.rows) for j, el in enumerate(row)
                         if el is not None},
            "reference_models": {f"M{i + 1}": m.to_dict() for i, m in enumerate(run.models)}}


def write_outputs(out_dir: Path, run: MIMORun | None, doc: dict, error: str | None, figures: bool = True,
                  minimal: bool = False) -> list[Path]:
    """As :func:`pipeline.record.artifacts.write_outputs` for a multivariable run: summary.json
    first, then (unless the run failed) its files; each complete or absent, any failure an OSError."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [write_json(out_dir / SUMMARY, doc)]
    if error or run is None:
        return files
    try:
        return files + write(out_dir, run, figures, minimal, doc.get("controller"))
    except OSError:
        raise
    except Exception as err:  # (a figure that cannot be drawn is a result not written, as a full disk is)
        raise OSError(f"{type(err).__name__}: {one_line(err)}") from err


def write(out_dir: Path, run: MIMORun, figures: bool, minimal: bool, controller: str | None = None) -> list[Path]:
    """The run's files (see the module doc); ``experiment.csv``'s sidecar names the controller
    group and the gains that took the data, so that the file can be tuned again as recorded data."""
    files = [write_json(out_dir / "controller.json", controller_doc(run))]
    if minimal:
        return files
    files.append(write_csv(out_dir / "experiment.csv", columns(run.raw)))
    initial = None if run.theta0 is None else run.controller.named(run.theta0)
    files.append(write_json(sidecar_path(out_dir / "experiment.csv"), sidecar(run.raw, initial, controller)))
    if run.validation is not None and run.target is not None:
        val = columns(run.validation)
        val.update({f"y_target{i + 1}": run.target[:, i] for i in range(run.target.shape[1])})
        files.append(write_csv(out_dir / "validation.csv", val, digits=10))
    if figures:
        files.append(experiment_figure(out_dir / "experiment.png", run))
        if run.step is not None:
            files.append(step_figure(out_dir / "step_matrix.png", run))
    return files


def experiment_figure(path: Path, run: MIMORun) -> Path:
    """Each input and output of the experiment, one row per channel."""
    plt = pyplot()
    n = run.raw.channels
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.6 * n), sharex=True, squeeze=False)
    t = run.raw.t
    for i in range(n):
        axes[i, 0].plot(t, run.raw.u[:, i], lw=0.8)
        axes[i, 0].set_ylabel(f"u{i + 1}")
        axes[i, 1].plot(t, run.raw.y[:, i], lw=0.8)
        axes[i, 1].set_ylabel(f"y{i + 1}")
    axes[0, 0].set_title(f"experiment ({run.raw.meta.get('loop', 'open')} loop): inputs")
    for ax in axes[-1]:
        ax.set_xlabel(f"t ({run.raw.meta.get('time_unit', 's')})")
    axes[0, 1].set_title("outputs")
    return save(plt, fig, path)


def step_figure(path: Path, run: MIMORun) -> Path:
    """Y[i, j]: output i after a unit step of reference j, the tuned loop (M on the diagonal)."""
    plt = pyplot()
    n = run.controller.n
    assert run.step is not None
    steps = run.step.shape[0]
    t = np.arange(steps) * run.raw.ts
    fig, axes = plt.subplots(n, n, figsize=(5 * n, 2.8 * n), sharex=True, squeeze=False)
    for i in range(n):
        for j in range(n):
            ax = axes[i, j]
            ax.plot(t, run.step[:, i, j], lw=1.2, label="tuned loop")
            if i == j:
                ax.plot(t, run.models[i].filter(np.ones(steps)), "k--", lw=0.9, label=f"M{i + 1}")
                ax.legend(fontsize=8, frameon=False)
            ax.set_title(f"r{j + 1} → y{i + 1}", fontsize=9)
            ax.grid(alpha=0.3)
    coupling = run.metrics.get("coupling")
    settled = [v for k, v in run.metrics.items() if k.startswith("settling_time_s_") and np.isfinite(v)]
    if settled:  # (the responses up to three times the slowest loop's settling)
        for ax in axes.ravel():
            ax.set_xlim(0, min(t[-1], 3 * max(settled)))
    for ax in axes[-1]:
        ax.set_xlabel(f"t ({run.raw.meta.get('time_unit', 's')})")
    fig.suptitle("step responses of the tuned loop" + (f" (coupling {coupling:.3g})" if coupling is not None else ""))
    return save(plt, fig, path)

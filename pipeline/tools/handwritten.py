"""The hand-written script the single-run benchmark measures ``python -m pipeline plant=g1 method=vrft``
against (``ddtune-bench --only single_run``): the same job written the way a control engineer would
write it once, with none of the project's code.

It does what the pipeline's run does, on the same data:

* G1 = 64/(s + 2)⁴ sampled by ZOH at 10 ms, a 30 s closed-loop unit step with the Ziegler–Nichols
  PID (KP 0.6, KI 0.381971, KD 0.23562, backward differences) and no noise;
* VRFT with the reference model M(s) = 1/(0.9039 s + 1)² (what ``reference_model: auto`` picks for
  this record), the filter L = M(1 − M), least squares on the PID's three regressors;
* validation: the tuned loop's 30 s step response, its overshoot and 2 % settling time, the
  loop's gain and phase margins from its frequency response, J over the record;
* three figures (experiment, validation, and the step of the tuned against the initial loop) as
  PNG at 72 dpi, two CSV files and a JSON summary;
* one MLflow run in a SQLite store: its params, metrics and these files as artifacts.

Usage: ``python -m pipeline.tools.handwritten FOLDER`` (the files in ``FOLDER/run``, the store
``FOLDER/mlflow.db``); ``python -m pipeline.tools.handwritten --loop JOBS FOLDER`` runs the
launchers' benchmark loop (:func:`loop`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy import signal


def pid_basis(ts: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The PID's three terms in z⁻¹ (backward differences): 1, ts/(1 − z⁻¹), (1 − z⁻¹)/ts."""
    return [(np.array([1.0]), np.array([1.0])), (np.array([ts]), np.array([1.0, -1.0])),
            (np.array([1.0, -1.0]) / ts, np.array([1.0]))]


def pid(theta: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """C(z⁻¹) = θᵀφ over the common denominator 1 − z⁻¹."""
    kp, ki, kd = theta
    num = kp * np.array([1.0, -1.0, 0.0]) + ki * np.array([ts, 0.0, 0.0]) + kd * np.array([1.0, -2.0, 1.0]) / ts
    return num, np.array([1.0, -1.0])


def _add(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """p + q, polynomials in ascending powers of z⁻¹."""
    k = max(p.size, q.size)
    return np.pad(p, (0, k - p.size)) + np.pad(q, (0, k - q.size))


def closed_loop(g: tuple[np.ndarray, np.ndarray], c: tuple[np.ndarray, np.ndarray], r: np.ndarray):
    """y and u of the loop u = C(r − y), y = G u (polynomials in z⁻¹)."""
    (bg, ag), (bc, ac) = g, c
    den = _add(np.convolve(ag, ac), np.convolve(bg, bc))
    return signal.lfilter(np.convolve(bg, bc), den, r), signal.lfilter(np.convolve(ag, bc), den, r)


def step_figures(t: np.ndarray, y: np.ndarray) -> dict[str, float]:
    final = y[-1]
    outside = np.flatnonzero(np.abs(y - final) > 0.02 * abs(final))
    return {"overshoot_pct": float(max(0.0, 100 * (y.max() - final) / final)),
            "settling_time_s": float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else 0.0}


def margins(g, c, ts: float) -> dict[str, float]:
    w = np.logspace(-3, np.log10(np.pi / ts), 4000)
    _, hg = signal.freqz(*g, worN=w * ts)
    _, hc = signal.freqz(*c, worN=w * ts)
    loop = hg * hc
    mag, phase = np.abs(loop), np.unwrap(np.angle(loop))
    out = {}
    i = np.flatnonzero(np.diff(np.sign(mag - 1.0)))
    if i.size:
        out["phase_margin_deg"] = float(180 + np.degrees(phase[i[0]]))
    j = np.flatnonzero(np.diff(np.sign(phase + np.pi)))
    if j.size:
        out["gain_margin_db"] = float(-20 * np.log10(mag[j[0]]))
    return out


def job(out: Path, duration: float = 30.0, plots: bool = True) -> dict[str, float]:
    """One run: the experiment, VRFT, the validation, the files in ``out`` and one MLflow run in the
    store and experiment set before (:func:`main` and :func:`loop` set them, once)."""
    import mlflow

    out.mkdir(parents=True, exist_ok=True)
    ts = 0.01
    n = int(round(duration / ts))
    t = np.arange(n) * ts
    numd, dend, _ = signal.cont2discrete(([64.0], [1, 8, 24, 32, 16]), ts, method="zoh")
    g = (numd[0], dend)  # (num and den of one length: the same coefficients in ascending powers of z⁻¹)
    theta0 = np.array([0.6, 0.381971, 0.23562])
    r = np.ones(n)
    y, u = closed_loop(g, pid(theta0, ts), r)

    # VRFT with L = M(1 − M): L ē = (1 − M)² y (ē = M⁻¹y − y), L u = M(1 − M) u, then least squares
    mn, md, _ = signal.cont2discrete(([1.0], np.polymul([0.9039, 1.0], [0.9039, 1.0])), ts, method="zoh")
    m_b, m_a = mn[0], md
    om_b = _add(m_a, -m_b)  # 1 − M = (A − B)/A
    e_l = signal.lfilter(np.convolve(om_b, om_b), np.convolve(m_a, m_a), y)
    u_l = signal.lfilter(np.convolve(m_b, om_b), np.convolve(m_a, m_a), u)
    phi = np.column_stack([signal.lfilter(b, a, e_l) for b, a in pid_basis(ts)])
    theta = np.linalg.lstsq(phi, u_l, rcond=None)[0]

    y1, u1 = closed_loop(g, pid(theta, ts), r)
    y_m = signal.lfilter(m_b, m_a, r)
    metrics = {"J": float(np.sum((y1 - y_m) ** 2)), "J0": float(np.sum((y - y_m) ** 2)), **step_figures(t, y1),
               **margins(g, pid(theta, ts), ts)}
    np.savetxt(out / "experiment.csv", np.column_stack([t, r, u, y]), delimiter=",", header="t,r,u,y", comments="")
    np.savetxt(out / "validation.csv", np.column_stack([t, r, u1, y1, y_m]), delimiter=",", header="t,r,u,y,y_model",
               comments="")
    if plots:
        _plots(out, t, r, {"experiment": ((y, "y"), (u, "u")), "validation": ((y1, "y"), (y_m, "M r")),
                           "step": ((y, "initial"), (y1, "tuned"))})
    gains = dict(zip(("KP", "KI", "KD"), map(float, theta), strict=True))
    (out / "summary.json").write_text(json.dumps({"params": gains, "metrics": metrics}, indent=2))

    with mlflow.start_run():
        mlflow.log_params({"plant": "g1", "method": "vrft", **{f"initial_{k}": v for k, v in
                                                               zip(("KP", "KI", "KD"), theta0, strict=True)}})
        mlflow.log_metrics({**metrics, **gains})
        for path in sorted(out.glob("*")):
            if path.suffix in (".csv", ".png", ".json"):
                mlflow.log_artifact(str(path))
    return {**gains, **metrics}


def _plots(out: Path, t: np.ndarray, r: np.ndarray, figures: dict) -> None:
    """The three figures as PNG at 72 dpi: each signal against the reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name, rows in figures.items():
        fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for k, (sig_, label) in enumerate(rows):
            ax[k].plot(t, r, "k--", lw=0.8)
            ax[k].plot(t, sig_, label=label)
            ax[k].legend()
        fig.savefig(out / f"{name}.png", dpi=72)
        plt.close(fig)


def main(folder: str) -> dict[str, float]:
    """The single run (30 s of data, with its figures) in ``folder``; its store is ``folder/mlflow.db``."""
    _store(Path(folder), "handwritten")
    return job(Path(folder) / "run", 30.0, plots=True)


def loop(folder: str, jobs: int, duration: float = 5.0) -> None:
    """The seed study's jobs one after another in this process, as a user would loop over them by
    hand: ``jobs`` runs of 5 s of data without figures, each in its own folder and MLflow run of
    ``folder/mlflow.db`` (the launchers' benchmark sets the sweep's CPU per job against this loop's)."""
    _store(Path(folder), "handwritten-loop")
    for i in range(jobs):
        job(Path(folder) / f"job{i}", duration, plots=False)


def _store(folder: Path, experiment: str) -> None:
    """MLflow's store ``folder/mlflow.db`` and ``experiment`` for the runs that follow."""
    import mlflow

    folder.mkdir(parents=True, exist_ok=True)
    mlflow.set_tracking_uri(f"sqlite:///{(folder / 'mlflow.db').resolve()}")
    mlflow.set_experiment(experiment)


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--loop":  # python -m pipeline.tools.handwritten --loop JOBS FOLDER
        loop(sys.argv[3], int(sys.argv[2]))
    else:
        print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else "handwritten")))

"""How well the data-based prediction of a tuned loop matches the truth, over simulation families.

    python -m pipeline.tools.prediction_study               # G1-G9, both experiments, 10 seeds
    python -m pipeline.tools.prediction_study --seeds 3 --plants g1 g4 --figure study.png --csv study.csv

The families: G1–G9 of the V-Tiger paper behind a 0.2 s input delay, measurement noise of std 0.002,
and two experiments of 40 s each:

* ``closed_square``: the loop with an initial PI, a square-wave reference of ±1 and period 20 s;
* ``open_prbs``: the plant alone driven by a PRBS of ±1 held for 0.5 s.

Every experiment predicts two controllers, the initial PI (``method=none``) and the PID tuned by
VRFT with M = ZOH 1/(0.5 s + 1) and L = M (1 − M), from the data alone (``validate.predictor``),
and compares them with the simulator's truth (:mod:`pipeline.stages.prediction`). The initial PI of each
plant comes from the SIMC rules (Skogestad, J. Process Control 2003) on a first-order-plus-delay
fit of its step response (an integrating plant: the integrating rule), with τc = θ: an engineer's
usual first controller, not part of what is predicted.

A figure is *right* when predicted and true agree within :data:`pipeline.stages.prediction.TOLERANCES`
(overshoot 3 points, settling 10 %, GM 1 dB, PM 5°), *unknown* when the prediction says the data
cannot tell (a settling longer than the record, a crossover where the data has no excitation),
and *covered* when the truth lies inside the band.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import config
from pipeline.config.compose import make_controller
from pipeline.stages.acquire import acquire
from pipeline.stages.prediction import TOLERANCES, check
from pipeline.stages.prefilter import prefilter
from pipeline.stages.tune import tune_offline

PLANTS = tuple(f"g{i}" for i in range(1, 10))
KINDS = {
    "closed_square": ["data=square", "data.period=20", "data.duration=40", "acquire.loop=closed"],
    "open_prbs": ["data=prbs", "data.hold=50", "data.duration=40", "acquire.loop=open"],
}
COMMON = ["plant.delay_s=0.2", "plant.noise_std=0.002", "controller=pid", "tracking.enabled=false", "plots=false"]
M = "method.reference_model={num: [1], den: [0.5, 1]}"
VRFT = ["method=vrft", M, "method.filter=m1m"]
NONE = ["method=none", M]
FIGURES = tuple(TOLERANCES)


def simc_pi(plant) -> dict[str, float]:
    """SIMC PI gains (KP, KI; backward-Euler integral) of a plant's linear model with τc = θ."""
    g = plant.linear_model()
    ts = g.ts
    n = int(200 / ts)
    y = g.filter(np.ones(n))
    t = np.arange(n) * ts
    if np.any(np.abs(g.poles - 1) < 1e-9):  # an integrator: y → k' (t − θ)
        slope = (y[-1] - y[-n // 4]) / (t[-1] - t[-n // 4])
        theta = t[-1] - y[-1] / slope
        kp = 1 / (slope * 2 * theta)
        return {"KP": float(kp), "KI": float(kp / (8 * theta)), "KD": 0.0}
    k = float(y[-1])
    t28, t63 = (float(t[np.argmax(y >= q * k)]) for q in (0.283, 0.632))
    tau = 1.5 * (t63 - t28)
    theta = max(t63 - tau, ts)
    kp = tau / (k * 2 * theta)
    ti = min(tau, 8 * theta)
    return {"KP": float(kp), "KI": float(kp / ti), "KD": 0.0}


def run_case(plant_name: str, kind: str, seed: int, predictor: str = "auto") -> list[dict[str, Any]]:
    """One experiment of a family, its two controllers predicted and checked: one row each."""

    rows = []
    base = [f"plant={plant_name}", *KINDS[kind], *COMMON, f"seed={seed}"]
    gains = simc_pi(config.load([*base, *NONE]).components.plant)
    initial = "acquire.initial_params={" + ", ".join(f"{k}: {v!r}" for k, v in gains.items()) + "}"
    for label, method in (("initial PI", NONE), ("VRFT PID", VRFT)):
        run = config.load([*base, *method, initial])
        comps, acq = run.components, run.settings.acquire
        plant = comps.plant
        ctl = make_controller(comps.controller_factory, plant.sample_time)
        th0 = ctl.check_theta(acq.initial_params, key=acq.initial_params_key)
        raw = acquire(plant, comps.source, ctl, th0, acq, comps.streams)
        data = prefilter(raw, comps.prefilter)
        res = tune_offline(comps.method, comps.solver, data, ctl, th0, None)
        found = check(comps.method, data, res, plant, predictor, comps.streams.prediction(), th0, comps.streams.truth())
        row: dict[str, Any] = {"plant": plant_name, "kind": kind, "seed": seed, "controller": label,
                               "stable": bool(found.truth.get("closed_loop_stable", 1.0)),
                               "predict_time_s": found.seconds}
        pred = found.prediction
        row["predictor"] = _predictor(pred)
        row["predicted_stable"] = None if pred is None else pred.stable
        row["horizon_s"] = (pred.step_y.size * data.ts) if pred is not None and pred.step_y is not None else np.nan
        for k in FIGURES:
            row[f"true_{k}"] = found.truth.get(k, np.nan)
            row[f"pred_{k}"] = np.nan if pred is None else pred.figures.get(k, np.nan)
            lo, hi = (np.nan, np.nan) if pred is None else pred.bands.get(k, (np.nan, np.nan))
            row[f"lo_{k}"], row[f"hi_{k}"] = lo, hi
            row[f"unknown_{k}"] = pred is not None and k in pred.unknown
        rows.append(row)
    return rows


def _predictor(pred) -> str:
    if pred is None:
        return "none"
    for key in ("periodic", "virtual", "output-error", "frequency response"):
        if key in pred.source:
            return {"output-error": "parametric", "frequency response": "spectral"}.get(key, key)
    return "?"


def judge(df):
    """Per row and figure: right / wrong / unknown / n/a, and covered."""
    import pandas as pd

    out = {}
    for k, tol in TOLERANCES.items():
        p, t, lo, hi = df[f"pred_{k}"], df[f"true_{k}"], df[f"lo_{k}"], df[f"hi_{k}"]
        err = (p - t).abs() / (t.abs() if k == "settling_time_s" else 1.0)
        longer = (k == "settling_time_s") & df[f"unknown_{k}"] & (t.isna() | (t > 0.9 * df["horizon_s"]))
        status = np.where(df[f"unknown_{k}"], "unknown", np.where(p.isna() & t.isna(), "n/a",
                                                                  np.where(err <= tol, "right", "wrong")))
        status = np.where(longer, "right", status)
        status = np.where(~df["stable"], "n/a", status)
        out[f"{k}_status"] = status
        out[f"{k}_covered"] = np.where((status == "right") | (status == "wrong"),
                                       ((lo <= t) & (t <= hi)) | longer, np.nan)
    return pd.DataFrame(out, index=df.index)


def summary(df):
    """Shares of right, unknown and covered figures per family and controller."""
    import pandas as pd

    j = pd.concat([df, judge(df)], axis=1)
    rows = []
    for (kind, ctl), g in j.groupby(["kind", "controller"]):
        row = {"family": kind, "controller": ctl, "runs": len(g),
               "stable agrees": f"{100 * np.mean(g['stable'] == g['predicted_stable'].fillna(True)):.0f} %"}
        for k in FIGURES:
            s = g[f"{k}_status"]
            judged = s.isin(["right", "wrong"])
            row[f"{k} right"] = f"{100 * np.mean(s[judged] == 'right'):.0f} %" if judged.any() else "-"
            row[f"{k} unknown"] = f"{100 * np.mean(s == 'unknown'):.0f} %"
            cov = g[f"{k}_covered"].dropna()
            row[f"{k} covered"] = f"{100 * cov.mean():.0f} %" if cov.size else "-"
        rows.append(row)
    return pd.DataFrame(rows)


def figure(df, path: Path) -> None:
    """Predicted against true overshoot and phase margin, one point per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    marks = {("closed_square", "initial PI"): ("o", "C0"), ("closed_square", "VRFT PID"): ("s", "C1"),
             ("open_prbs", "initial PI"): ("^", "C2"), ("open_prbs", "VRFT PID"): ("D", "C3")}
    for ax, k, label, unit, tol in ((axes[0], "overshoot_pct", "overshoot", "%", 3.0),
                                    (axes[1], "phase_margin_deg", "phase margin", "deg", 5.0)):
        shown = df["stable"] & df[f"pred_{k}"].notna() & df[f"true_{k}"].notna()
        for (kind, ctl), (m, c) in marks.items():
            pick = (df["kind"] == kind) & (df["controller"] == ctl) & df["stable"]
            g = df[pick & shown]
            unknown = int((df[pick][f"unknown_{k}"]).sum())
            if g.empty and not unknown:
                continue
            x, y = g[f"true_{k}"], g[f"pred_{k}"]
            yerr = np.vstack([y - g[f"lo_{k}"], g[f"hi_{k}"] - y]).clip(min=0)
            more = f" (+{unknown} unknown)" if unknown else ""
            ax.errorbar(x, y, yerr=yerr, fmt=m, color=c, ms=4, lw=0.6, alpha=0.75,
                        label=f"{kind.replace('_', ' ')}, {ctl}: {len(g)}{more}")
        vals = np.concatenate([df.loc[shown, f"true_{k}"], df.loc[shown, f"pred_{k}"]])
        pad = 0.05 * (vals.max() - vals.min() + 1)
        xs = np.array([vals.min() - pad, vals.max() + pad])
        ax.plot(xs, xs, "k-", lw=0.8)
        ax.fill_between(xs, xs - tol, xs + tol, color="0.85", label=f"±{tol:g} {unit}")
        ax.set_xlim(*xs)
        ax.set_ylim(*xs)
        ax.set_xlabel(f"true {label} [{unit}]")
        ax.set_ylabel(f"predicted {label} [{unit}]")
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    n = int(df["seed"].nunique())
    fig.suptitle(f"Predicted vs true, G1-G9 + 0.2 s delay, noise 0.002, {n} seeds, stable loops "
                 "(bars: the reported band; unknown: the data cannot tell)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study(plants=PLANTS, kinds=tuple(KINDS), seeds=range(10), predictor: str = "auto", jobs: int = 1):
    """All cases as one table (pandas), one row per predicted controller."""
    import pandas as pd

    cases = [(p, k, s, predictor) for p in plants for k in kinds for s in seeds]
    if jobs > 1:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=jobs)(delayed(run_case)(*c) for c in cases)
    else:
        parts = [run_case(*c) for c in cases]
    return pd.DataFrame([r for part in parts for r in part])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="ddtune-prediction-study", description=__doc__.split("\n")[0])
    parser.add_argument("--plants", nargs="+", default=list(PLANTS))
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=list(KINDS))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--predictor", default="auto")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--csv", type=Path, default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    import pandas as pd

    df = study(args.plants, args.kinds, range(args.seeds), args.predictor, args.jobs)
    if args.csv:
        df.to_csv(args.csv, index=False)
    if args.figure:
        figure(df, args.figure)
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(summary(df).to_string(index=False))
    print(f"predict time: median {df['predict_time_s'].median():.3f} s, max {df['predict_time_s'].max():.3f} s; "
          f"predictors used: {dict(df['predictor'].value_counts())}")


if __name__ == "__main__":
    main()

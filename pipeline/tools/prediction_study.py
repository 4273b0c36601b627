"""How well the data-based prediction of a tuned loop matches the truth, and whether the verdict a
recorded run would get is right, over simulation families.

    python -m pipeline.tools.prediction_study                        # G1-G9, both experiments, 10 seeds
    python -m pipeline.tools.prediction_study --family extended --seeds 10 --jobs 2
    python -m pipeline.tools.prediction_study --seeds 3 --plants g1 g4 --figure study.png --csv study.csv

Two families of plants (``--family``):

* ``g``: G1–G9 of the V-Tiger paper behind a 0.2 s input delay, measurement noise of std 0.002,
  sampled at 0.01 s; experiments of 40 s, a square wave of period 20 s; the tuned PID is VRFT's with
  M = ZOH 1/(0.5 s + 1) and L = M (1 − M).
* ``extended``: five plants no preset contains, noise 0.005, sampled at 0.05 s, experiments of
  180 s, a square wave of period 60 s: ``resonant`` 1/(s² + 0.3 s + 1) (ζ = 0.15),
  ``nonminimum_phase`` (1 − s)/((s + 1)(0.5 s + 1)), ``integrating`` 1/(s (s + 1)), ``dead_time``
  e^{−1.5 s}/(2 s + 1), ``stiff`` 1/((10 s + 1)(0.1 s + 1)); the tuned PID is VRFT's with
  ``reference_model: auto`` (half as fast as the initial loop) and L = M (1 − M), and a "fast PID",
VRFT's with M six times as fast as the initial loop (``method.reference_model.speed=6``): on the
non-minimum-phase, resonant and dead-time plants it is unstable or hardly better than the initial PI: what
the verdict must see.

Each plant gets two experiments (``--kinds``): ``closed_square``, the loop with an initial PI and a
square-wave reference of ±1; ``open_prbs``, the plant alone driven by a PRBS of ±1 (bits of 0.5 s;
1 s in ``extended``; the integrating plant, which drifts in open loop, gets the PRBS as the
reference of its closed loop instead: ``closed_prbs``). The initial PI comes from the SIMC rules
(Skogestad, J. Process Control 2003) on a first-order-plus-delay fit of the plant's step response
(an integrating plant: the integrating rule), with τc = θ: an engineer's usual first controller (the
resonant plant, whose step is no lag and delay, gets an integral-dominant PI, KP 0.1, KI 0.15).

Every experiment predicts its controllers, the initial PI (``method=none``) and the tuned ones, from
the data alone (``validate.predictor``), through the pipeline's own validate stage, which also runs
the simulator's truth (:mod:`pipeline.stages.prediction`). A figure is *right* when predicted and
true agree within :data:`methods.predict.common.TOLERANCES` (overshoot 3 points, settling 10 %,
GM 1 dB, PM 5°), *unknown* when the prediction says the data cannot tell (and the truth is
defined), and *covered* when the truth lies inside the band. The verdict of each closed-loop
controller is also judged as a recorded run would judge it (no validation run: the prediction
alone) and checked against the truth: an ``improved`` verdict whose true J is not below J0 is
*false*.
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from methods.core.errors import DataError
from methods.predict.common import tolerance
from pipeline import config
from pipeline.config.compose import make_controller
from pipeline.record.console import markdown_table
from pipeline.stages.acquire import acquire
from pipeline.stages.prediction import LABELS, check
from pipeline.stages.prefilter import prefilter
from pipeline.stages.tune import tune_offline
from pipeline.stages.validate import Validation, initial_metrics, validate
from pipeline.stages.verdict import judge
from pipeline.tools import Progress, output_path

#: The figures judged.
FIGURES = ("overshoot_pct", "settling_time_s", "gain_margin_db", "phase_margin_deg")


@dataclass(frozen=True)
class Family:
    """Plants (name → overrides), experiments (kind → overrides), what they share, the tuned method."""

    plants: dict[str, list[str]]
    kinds: dict[str, list[str]]
    common: list[str]
    tuned: list[str]
    title: str
    #: a second tuned controller, aggressive, that the verdict must not call improved where it is not
    fast: list[str] | None = None
    initial: list[str] = field(default_factory=lambda: ["method=none"])
    #: initial PI gains where the SIMC rules do not apply (a resonant plant's step is no lag and delay)
    gains: dict[str, dict[str, float]] = field(default_factory=dict)
    #: plants that are never run in open loop (an integrator drifts away): their PRBS is a reference
    closed_only: tuple[str, ...] = ()


G = Family(
    plants={f"g{i}": [f"plant=g{i}"] for i in range(1, 10)},
    kinds={"closed_square": ["data=square", "data.period=20", "data.duration=40", "acquire.loop=closed"],
           "open_prbs": ["data=prbs", "data.hold=50", "data.duration=40", "acquire.loop=open"]},
    common=["plant.delay_s=0.2", "plant.noise_std=0.002"],
    tuned=["method=vrft", "method.reference_model={num: [1], den: [0.5, 1]}", "method.filter=m1m"],
    initial=["method=none", "method.reference_model={num: [1], den: [0.5, 1]}"],
    title="G1-G9 + 0.2 s delay, noise 0.002",
)

EXTENDED = Family(
    plants={"resonant": ["plant=tf", "plant.num=[1]", "plant.den=[1, 0.3, 1]"],
            "nonminimum_phase": ["plant=tf", "plant.num=[-1, 1]", "plant.den=[0.5, 1.5, 1]"],
            "integrating": ["plant=tf", "plant.num=[1]", "plant.den=[1, 1, 0]"],
            "dead_time": ["plant=tf", "plant.num=[1]", "plant.den=[2, 1]", "plant.delay_s=1.5"],
            "stiff": ["plant=tf", "plant.num=[1]", "plant.den=[1, 10.1, 1]"]},
    kinds={"closed_square": ["data=square", "data.period=60", "data.duration=180", "acquire.loop=closed"],
           "open_prbs": ["data=prbs", "data.hold=20", "data.duration=180", "acquire.loop=open"]},
    common=["plant.sample_time=0.05", "plant.noise_std=0.005"],
    tuned=["method=vrft", "method.filter=m1m"],
    fast=["method=vrft", "method.filter=m1m", "method.reference_model.speed=6"],
    initial=["method=none"],
    title="five families beyond G1-G9, noise 0.005",
    gains={"resonant": {"KP": 0.1, "KI": 0.15, "KD": 0.0}},  # integral-dominant: GM 8 dB, PM 93 deg
    closed_only=("integrating",),
)

FAMILIES = {"g": G, "extended": EXTENDED}
COMMON = ["controller=pid", "tracking.enabled=false", "plots=false"]


def simc_pi(plant) -> dict[str, float]:
    """SIMC PI gains (KP, KI; backward-Euler integral) of a plant's linear model with τc = θ."""
    g = plant.linear_model()
    ts = g.ts
    n = int(400 / ts)
    y = g.filter(np.ones(n))
    t = np.arange(n) * ts
    if np.any(np.abs(g.poles - 1) < 1e-9):  # an integrator: y → k' (t − θ)
        slope = (y[-1] - y[-n // 4]) / (t[-1] - t[-n // 4])
        theta = max(t[-1] - y[-1] / slope, ts)
        kp = 1 / (slope * 2 * theta)
        return {"KP": float(kp), "KI": float(kp / (8 * theta)), "KD": 0.0}
    k = float(y[-1])
    t28, t63 = (float(t[np.argmax(y / k >= q)]) for q in (0.283, 0.632))
    tau = 1.5 * (t63 - t28)
    theta = max(t63 - tau, ts)
    kp = tau / (k * 2 * theta)
    ti = min(tau, 8 * theta)
    return {"KP": float(kp), "KI": float(kp / ti), "KD": 0.0}


#: The metrics a recorded run would have (no validation run): the data's, the method's, the prediction's.
RECORDED = ("J0", "J0_track", "initial_", "predicted_", "predict_time_s", "tune_time_s", "cost", "feasible")


def recorded_view(metrics: dict[str, float], result_metrics: dict[str, float]) -> dict[str, float]:
    """The metrics of ``metrics`` that a recorded run of the same data would have."""
    return {k: v for k, v in metrics.items() if k.startswith(RECORDED) or k in result_metrics}


def run_case(family: str, plant_name: str, kind: str, seed: int, predictor: str = "auto") -> list[dict[str, Any]]:
    """One experiment of a family, its two controllers predicted and checked: one row each."""
    fam = FAMILIES[family]
    rows = []
    experiment = fam.kinds[kind]
    if plant_name in fam.closed_only and "acquire.loop=open" in experiment:
        experiment = [o.replace("acquire.loop=open", "acquire.loop=closed") for o in experiment]
        kind = kind.replace("open", "closed")
    base = [*fam.plants[plant_name], *experiment, *fam.common, *COMMON, f"seed={seed}",
            f"validate.predictor={predictor}"]
    gains = fam.gains.get(plant_name) or simc_pi(config.load([*base, *fam.initial]).components.plant)
    initial = "acquire.initial_params={" + ", ".join(f"{k}: {v!r}" for k, v in gains.items()) + "}"
    controllers = [("initial PI", fam.initial), ("tuned PID", fam.tuned)]
    if fam.fast:
        controllers.append(("fast PID", fam.fast))
    for label, method in controllers:
        run = config.load([*base, *method, initial])
        comps, acq = run.components, run.settings.acquire
        plant = comps.plant
        ctl = make_controller(comps.controller_factory, plant.sample_time)
        th0 = ctl.check_theta(acq.initial_params, key=acq.initial_params_key)
        raw = acquire(plant, comps.source, ctl, th0, acq, comps.streams)
        data = prefilter(raw, comps.prefilter)
        res = tune_offline(comps.method, comps.solver, data, ctl, th0, None)
        m = comps.method.reference_tf(raw.ts)
        theta0 = th0 if kind.startswith("closed") else None
        try:
            val = validate(plant, raw, data, res, m, comps.streams, warmup_s=acq.warmup_s, method=comps.method,
                           predictor=predictor, theta0=theta0)
            metrics = val.metrics
        except DataError:  # the tuned loop diverges: the run fails, and what the data said of it still counts
            found = check(comps.method, data, res, plant, predictor, comps.streams.prediction(), theta0,
                          comps.streams.truth(), raw=raw, m=m)
            metrics = {**initial_metrics(raw, m), **res.metrics, **found.metrics, "closed_loop_stable": 0.0,
                       "J": np.inf}
            val = Validation(metrics=metrics, loop=None, y_model=None, check=found)
        found = val.check
        pred = None if found is None else found.prediction
        truth = {} if found is None else found.truth
        row: dict[str, Any] = {"family": family, "plant": plant_name, "kind": kind, "seed": seed, "controller": label,
                               "stable": bool(val.metrics.get("closed_loop_stable", 1.0)),
                               "predict_time_s": val.metrics.get("predict_time_s", np.nan)}
        row["predicted_stable"] = None if pred is None else pred.stable
        row["horizon_s"] = (pred.step_y.size * data.ts) if pred is not None and pred.step_y is not None else np.nan
        for k in FIGURES:
            row[f"true_{k}"] = truth.get(k, np.nan)
            row[f"pred_{k}"] = np.nan if pred is None else pred.figures.get(k, np.nan)
            lo, hi = (np.nan, np.nan) if pred is None else pred.bands.get(k, (np.nan, np.nan))
            row[f"lo_{k}"], row[f"hi_{k}"] = lo, hi
            row[f"unknown_{k}"] = pred is not None and k in pred.unknown
        for k in ("J", "J0", "predicted_J", "predicted_J_lo", "predicted_J_hi", "predicted_J0"):
            row[k] = val.metrics.get(k, np.nan)
        row["true_window_J"] = truth.get("J", np.nan)
        if raw.meta.get("loop") == "closed":
            verdict = judge(recorded_view(val.metrics, res.metrics), res, None, raw, None, th0,
                            comps.method.name)
            row["recorded_verdict"] = verdict.verdict
            row["recorded_reasons"] = "; ".join(verdict.reasons)
        rows.append(row)
    return rows


def judge_rows(df):
    """Per row and figure: right / wrong / unknown / n/a, and covered."""
    import pandas as pd

    out = {}
    for k in FIGURES:
        p, t, lo, hi = df[f"pred_{k}"], df[f"true_{k}"], df[f"lo_{k}"], df[f"hi_{k}"]
        tol = np.array([tolerance(k, v) if np.isfinite(v) else np.nan for v in t])
        err = (p - t).abs()
        defined = t.notna() & df["stable"]
        status = np.where(~defined, "n/a", np.where(df[f"unknown_{k}"] | p.isna(), "unknown",
                                                   np.where(err <= tol, "right", "wrong")))
        out[f"{k}_status"] = status
        out[f"{k}_covered"] = np.where((status == "right") | (status == "wrong"), (lo <= t) & (t <= hi), np.nan)
    out["false_improved"] = (df.get("recorded_verdict") == "improved") & ~(df["J"] < df["J0"])
    return pd.DataFrame(out, index=df.index)


def summary(df):
    """Shares of reported, right and covered figures per family, experiment and controller."""
    import pandas as pd

    j = pd.concat([df, judge_rows(df)], axis=1)
    rows = []
    for (kind, ctl), g in j.groupby(["kind", "controller"]):
        stable = g["stable"]
        row = {"experiment": kind, "controller": ctl, "runs": len(g), "stable": int(stable.sum()),
               "stability right": f"{100 * np.mean(g['stable'] == g['predicted_stable'].fillna(True)):.0f} %"}
        for k in FIGURES:
            s = g[f"{k}_status"]
            defined = s != "n/a"
            judged = s.isin(["right", "wrong"])
            label = LABELS[k][0]
            row[f"{label} reported"] = f"{100 * judged[defined].mean():.0f} %" if defined.any() else "-"
            row[f"{label} right"] = f"{100 * np.mean(s[judged] == 'right'):.0f} %" if judged.any() else "-"
            cov = g[f"{k}_covered"].dropna()
            row[f"{label} covered"] = f"{100 * cov.mean():.0f} %" if cov.size else "-"
        if "recorded_verdict" in g:
            verdicts = g["recorded_verdict"].dropna()
            row["recorded verdicts"] = ", ".join(f"{v} {n}" for v, n in verdicts.value_counts().items())
            row["false improved"] = int(g["false_improved"].sum())
        rows.append(row)
    return pd.DataFrame(rows)


def claims(df) -> dict[str, float]:
    """The shares the docs claim over the whole table: figures reported where the truth is
    defined, right among those reported, truths inside their band, stability right, and the
    number of false ``improved`` verdicts."""
    j = judge_rows(df)
    status = np.concatenate([j[f"{k}_status"].to_numpy() for k in FIGURES])
    covered = np.concatenate([j[f"{k}_covered"].to_numpy(dtype=float) for k in FIGURES])
    defined, judged = status != "n/a", np.isin(status, ["right", "wrong"])
    return {"reported": float(judged[defined].mean()), "right": float(np.mean(status[judged] == "right")),
            "covered": float(np.nanmean(covered)),
            "stability_right": float(np.mean(df["stable"] == df["predicted_stable"].fillna(True))),
            "false_improved": int(j["false_improved"].sum())}


def figure(df, path: Path, title: str) -> None:
    """Predicted against true overshoot, settling time, GM and PM, one point per run with its band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 4.4))
    kinds = sorted(df["kind"].unique())
    marks = {(kind, ctl): (m, f"C{i}") for i, (kind, ctl, m) in enumerate(
        (kind, ctl, m) for kind in kinds for ctl, m in (("initial PI", "o"), ("tuned PID", "s"), ("fast PID", "^")))}
    for ax, k in zip(axes, FIGURES, strict=True):
        label, unit = LABELS[k]
        shown = df["stable"] & df[f"pred_{k}"].notna() & df[f"true_{k}"].notna()
        if not shown.any():
            continue
        for (kind, ctl), (m, c) in marks.items():
            g = df[shown & (df["kind"] == kind) & (df["controller"] == ctl)]
            if g.empty:
                continue
            x, y = g[f"true_{k}"], g[f"pred_{k}"]
            yerr = np.vstack([y - g[f"lo_{k}"], g[f"hi_{k}"] - y]).clip(min=0)
            ax.errorbar(x, y, yerr=yerr, fmt=m, color=c, ms=3.5, lw=0.6, alpha=0.75,
                        label=f"{kind.replace('_', ' ')}, {ctl}: {len(g)}")
        vals = np.concatenate([df.loc[shown, f"true_{k}"], df.loc[shown, f"pred_{k}"]])
        pad = 0.05 * (vals.max() - vals.min() + 1e-9)
        xs = np.linspace(vals.min() - pad, vals.max() + pad, 50)
        tol = np.array([tolerance(k, v) for v in xs])
        ax.plot(xs, xs, "k-", lw=0.8)
        ax.fill_between(xs, xs - tol, xs + tol, color="0.85")
        ax.set_xlim(xs[0], xs[-1])
        ax.set_ylim(xs[0], xs[-1])
        ax.set_xlabel(f"true {label} [{unit}]")
        ax.set_ylabel(f"predicted {label} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    n = int(df["seed"].nunique())
    fig.suptitle(f"Predicted vs true, {title}, {n} seeds, stable loops (bars: the reported band; grey: the "
                 "tolerance)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def study(family: str = "g", plants=None, kinds=None, seeds=range(10), predictor: str = "auto", jobs: int = 1,
          show_progress: bool = False):
    """All cases as one table (pandas), one row per predicted controller."""
    import pandas as pd

    fam = FAMILIES[family]
    cases = [(family, p, k, s, predictor) for p in (plants or fam.plants) for k in (kinds or fam.kinds)
             for s in seeds]
    progress = Progress(len(cases), "experiments") if show_progress else None
    if jobs > 1:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=jobs, return_as="generator")(delayed(run_case)(*c) for c in cases)
    else:
        results = (run_case(*c) for c in cases)
    rows = []
    for part in results:  # (in the cases' order, as each is done)
        rows += part
        if progress:
            progress.step()
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="ddtune-prediction-study",
                                     description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--family", default="g", choices=list(FAMILIES),
                        help="g: G1-G9 behind a 0.2 s delay; extended: resonant, non-minimum-phase, integrating, "
                             "dead-time and stiff plants (default: g)")
    parser.add_argument("--plants", nargs="+", default=None, help="a subset of the family's plants")
    parser.add_argument("--kinds", nargs="+", default=None, choices=["closed_square", "open_prbs"],
                        help="the experiments (default: both)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per plant and experiment (default: 10)")
    parser.add_argument("--predictor", default="auto", help="validate.predictor (default: auto)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib)")
    parser.add_argument("--figure", type=Path, default=None,
                        help="write the predicted-vs-true figure here (a bare name: into outputs/)")
    parser.add_argument("--csv", type=Path, default=None,
                        help="write one row per predicted controller here (a bare name: into outputs/)")
    args = parser.parse_args(argv)
    fam = FAMILIES[args.family]
    unknown = sorted(set(args.plants or ()) - set(fam.plants))
    if unknown:
        parser.error(f"--plants: {', '.join(unknown)} not in family {args.family} ({', '.join(fam.plants)})")
    logging.basicConfig(level=logging.ERROR)

    n = len(args.plants or fam.plants) * len(args.kinds or fam.kinds) * args.seeds
    print(f"prediction study ({args.family}): {n} experiments on {args.jobs} process(es); each takes 2-6 s of one "
          f"core, about {n * 4 / max(args.jobs, 1) / 60:.0f} min in all (progress below)", file=sys.stderr, flush=True)
    df = study(args.family, args.plants, args.kinds, range(args.seeds), args.predictor, args.jobs, show_progress=True)
    if args.csv:
        df.to_csv(path := output_path(args.csv), index=False)
        print(f"wrote {len(df)} rows to {path}", file=sys.stderr)
    if args.figure:
        figure(df, path := output_path(args.figure), fam.title)
        print(f"wrote the figure to {path}", file=sys.stderr)
    print(markdown_table(summary(df)))
    c = claims(df)
    print(f"figures reported where defined {100 * c['reported']:.0f} %, right {100 * c['right']:.0f} %, covered "
          f"{100 * c['covered']:.0f} %; stability right {100 * c['stability_right']:.0f} %; false 'improved' "
          f"verdicts {c['false_improved']}")
    print(f"predict time: median {df['predict_time_s'].median():.3f} s, max {df['predict_time_s'].max():.3f} s")


if __name__ == "__main__":
    main()

"""Benchmark figures (printed, never asserted in tests).

    ddtune-bench            # all figures (or python -m pipeline.tools.bench)
    ddtune-bench --quick    # skip the end-to-end subprocess timings

Figures:

* VRFT tune time at N = 2 000, 20 000 and 200 000 samples (G1, closed-loop step data, PID): the
  cost must grow about linearly, so the time per sample is printed too;
* the end-to-end wall time of ``python -m pipeline plant=g1 method=vrft`` (median of 3, with a warm
  MLflow store) next to the bare import time of its dependency stack (hydra, numpy, scipy.signal,
  python-control, pandas, matplotlib, the MLflow client and its SQL store); target ≤ 1.5×.

* the CPU of that run against :mod:`pipeline.tools.handwritten`, the same job written by hand as
  a short script (target ≤ 1.15×), with and without the prediction, and where the run's CPU goes;

* the M-VRFT-D tune stage of Table 1's Case 1 (target ≤ 0.1 s; the paper: 41.8 s in MATLAB), the
  same stage written one candidate at a time (:mod:`pipeline.tools.naive`; target: the batched stage
  ≥ 100× faster) and the whole Table-1 sweep with the joblib launcher on 2 workers (target ≤ 30 s).

* the online FRIT-RLS run of the 1-DOF preset, compiled (numba, target ≥ 1000× real time) and in
  Python (target ≥ 100×), with their SSE (equal);

* the closed loop of the USM (Table 1's 20 s sinusoid at 1 kHz, the compensated PID) and of the DC
  motor (one 10 s step at 100 Hz, the Ziegler–Nichols PID), compiled (numba) and in Python, with
  the largest difference between them (zero);

* the data-based prediction's time beside the run's tune + validate time (target ≤ 20 %), for a
  periodic, a parametric and a virtual-response prediction.

* a 200-job VRFT seed study (``plots=false``) through joblib, a private Ray and submitit's local
  executor, each on 2 workers: jobs per second, the wall-clock overhead beyond the jobs' own
  compute (``total_time_s``), i.e. (wall × workers − Σ compute) / jobs, and the CPU per job beyond
  the hand-written loop's per run (the same jobs one after another in one process:
  :func:`pipeline.tools.handwritten.loop`); target ≤ 0.3 s on joblib and Ray, each run as typed and
  without the prediction, which the loop does not do (``--jobs`` sets the size;
  :mod:`pipeline.tools.bench_launchers`).

Later issues append their figures to :data:`BENCHMARKS`.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from methods.core.controllers import pid
from methods.core.errors import one_line
from methods.core.experiment import Experiment
from methods.mvrft import ModifiedVRFTD
from methods.optim.cmaes import CMAES
from methods.optim.least_squares import LeastSquares
from methods.optim.pso import PSO
from methods.vrft import VRFT
from methods.vtiger.method import VTiger
from pipeline import config
from pipeline.config.compose import make_controller
from pipeline.config.context import config_dir
from pipeline.stages.acquire import acquire
from pipeline.stages.loop import closed_loop
from pipeline.stages.prediction import predict
from pipeline.stages.prefilter import prefilter
from pipeline.stages.tune import tune_offline
from pipeline.stages.validate import validate
from pipeline.tools import naive
from pipeline.tools.bench_device import device_sessions
from pipeline.tools.bench_launchers import LAUNCHERS, children_cpu, launcher_overhead
from pipeline.tools.bench_loops import frit_rls_online, nonlinear_loops
from plants.linear import LinearPlant
from plants.usm import UltrasonicMotor

STACK = ("hydra, omegaconf, numpy, scipy.signal, control, pandas, matplotlib.pyplot, "
         "mlflow.tracking, mlflow.store.tracking.sqlalchemy_store")


def _best_of(fn: Callable[[], object], repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def vrft_scaling(sizes=(2_000, 20_000, 200_000)) -> list[tuple[str, str, str]]:
    import numpy as np

    ts = 0.01
    plant = LinearPlant([64.0], [1.0, 8.0, 24.0, 32.0, 16.0], sample_time=ts, noise_std=1e-3, seed=0)
    ctrl = pid(ts)
    method = VRFT({"num": [1.0], "den": [1.0, 2.0, 1.0]}, filter="m1m")
    rows = []
    times = []
    for n in sizes:
        r = np.where((np.arange(n) // 1500) % 2 == 0, 1.0, -1.0)
        data = closed_loop(plant, ctrl.tf([0.6, 0.381971, 0.23562]), r, seed=0)
        exp = Experiment(ts=ts, t=np.arange(n) * ts, r=r, u=data.u, y=data.y)
        t = _best_of(lambda exp=exp: method.tune(exp, ctrl, LeastSquares(), None), repeat=20 if n < 100_000 else 5)
        times.append(t)
        rows.append((f"VRFT tune, N = {n:,}", f"{t * 1e3:.2f} ms ({t / n * 1e9:.0f} ns/sample)", "≈ linear in N"))
    rows.append((f"VRFT time growth, N = {sizes[-2]:,} → {sizes[-1]:,}", f"{times[-1] / times[-2]:.1f}×",
                 f"≈ {sizes[-1] / sizes[-2]:.0f}× (linear)"))
    return rows


def _timed(cmd: list[str], cwd: Path) -> float:
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {res.stderr.strip().splitlines()[-1:]}")
    return elapsed


def end_to_end(repeat: int = 3) -> list[tuple[str, str, str]]:
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        run = [sys.executable, "-m", "pipeline", "plant=g1", "method=vrft"]
        _timed(run, cwd)  # creates the store (schema migrations happen once per store)
        runs = [_timed(run, cwd) for _ in range(repeat)]
        imports = [_timed([sys.executable, "-c", f"import {STACK}"], cwd) for _ in range(repeat)]
    e2e, imp = statistics.median(runs), statistics.median(imports)
    return [("`python -m pipeline plant=g1 method=vrft` wall time", f"{e2e:.2f} s", ""),
            ("bare import of the dependency stack", f"{imp:.2f} s", ""),
            ("end-to-end / import", f"{e2e / imp:.2f}×", "≤ 1.5×")]


def mvrft_d_case1(repeat: int = 5) -> list[tuple[str, str, str]]:
    """Wall time of the M-VRFT-D tune stage, Case 1 (N = 2000), CMA-ES to convergence or 500 generations."""
    import numpy as np

    ts, n = 1e-3, 2000
    t = np.arange(n) * ts
    r = 15 * np.sin(2 * np.pi * t / 2)
    c = pid(ts, form="velocity", bounds={"lb": [0, 0, 0], "ub": [400, 4, 2000]})
    d0 = closed_loop(UltrasonicMotor(load=True), c.tf([4.0, 0.1, 1.0]), r, seed=0)
    exp = Experiment(ts=ts, t=t, r=r, u=d0.u, y=d0.y)
    method = ModifiedVRFTD({"num": [1e-6, 2e-3, 1.0], "den": [2.5e-5, 1e-2, 1.0]})
    results = []
    t_best = _best_of(lambda: results.append(method.tune(exp, c, CMAES(seed=0), np.array([4.0, 0.1, 1.0]))), repeat)
    res = results[-1]
    t_naive = _best_of(lambda: results.append(naive.tune(method, exp, c, np.array([4.0, 0.1, 1.0]))), 3)
    _, j_naive, n_naive = results[-1]
    return [("M-VRFT-D tune, Case 1 (N = 2000)", f"{t_best:.3f} s ({len(res.history)} generations, "
             f"{res.n_evals} evaluations)", "≤ 0.1 s (paper: 41.8 s in MATLAB)"),
            ("the same stage one candidate at a time (cma's own loop and bounds, lfilter per candidate)",
             f"{t_naive:.3f} s ({n_naive} evaluations; J {j_naive:.6g} against {res.metrics['J_mvrft_d']:.6g}): "
             f"the batched stage {t_naive / t_best:.1f}× faster", "≥ 100×")]


def table1_sweep() -> list[tuple[str, str, str]]:
    """Wall time of the whole Table-1 sweep (21 jobs) with the joblib launcher on 2 workers."""
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        _timed([sys.executable, "-m", "pipeline", "plant=g1", "method=vrft", "data.duration=1"], cwd)  # store
        t = _timed([sys.executable, "-m", "pipeline", "-m", "experiment=table1", "hydra/launcher=joblib",
                    "hydra.launcher.n_jobs=2"], cwd)
    return [("Table-1 sweep, 21 jobs, joblib on 2 workers", f"{t:.1f} s", "≤ 30 s")]


def vtiger_nine() -> list[tuple[str, str, str]]:
    """The nine V-Tiger tune stages of G1–G9 (100 s step data, PSO 40 × 60), one after another: on
    the paper's periodic extension (hold 0, the target's figure), and with the G1–G9 preset's hold,
    whose period is (1 + hold) times as long, and so is each candidate's virtual response."""
    hold = config.load(["experiment=vtiger_g1_g9", "tracking.enabled=false"]).components.method.step.hold
    steps = _g_family_steps()
    paper, slowest = _vtiger_stages(steps, 0)
    rows = [("V-Tiger, nine tune stages G1–G9 (100 s data, PSO 40 × 60), the paper's periodic extension (hold 0)",
             f"{paper:.1f} s (slowest {slowest[0]}: {slowest[1]:.2f} s)", "≤ 3 s (naive prototype: 16.6 s per plant)")]
    if hold:
        total, slowest = _vtiger_stages(steps, hold)
        rows.append((f"the same with the preset's hold {hold} (experiment=vtiger_g1_g9: a period {1 + hold}× as long)",
                     f"{total:.1f} s (slowest {slowest[0]}: {slowest[1]:.2f} s), {total / paper:.1f}× hold 0", ""))
    return rows


#: The Ziegler–Nichols PID of the V-Tiger paper's eq (22), the initial controller of G1–G9.
ZN = (0.6, 0.381971, 0.23562)


def _g_family_steps() -> list[tuple[str, Experiment]]:
    """The 100 s step experiment of each of G1–G9 under :data:`ZN` (ts = 0.01 s)."""
    import numpy as np
    import yaml

    conf = config_dir() / "plant"
    ts, n = 0.01, 10000
    steps = []
    for i in range(1, 10):
        spec = yaml.safe_load((conf / f"g{i}.yaml").read_text())
        plant = LinearPlant(list(spec["num"]), list(spec["den"]), sample_time=ts)
        d = closed_loop(plant, pid(ts).tf(np.array(ZN)), np.ones(n))
        steps.append((f"g{i}", Experiment(ts=ts, t=np.arange(n) * ts, r=np.ones(n), u=d.u, y=d.y)))
    return steps


def _vtiger_stages(steps: list[tuple[str, Experiment]], hold: int) -> tuple[float, tuple[str, float]]:
    """(total, (slowest plant, its time)) of the tune stages on ``steps`` with ``hold``."""
    import numpy as np

    total, worst = 0.0, ("", 0.0)
    for name, exp in steps:
        method, c, solver = VTiger(hold=hold), pid(exp.ts), PSO(seed=0)
        t0 = time.perf_counter()
        method.tune(exp, c, solver, np.array(ZN))
        dt = time.perf_counter() - t0
        total += dt
        worst = max(worst, (name, dt), key=lambda w: w[1])
    return total, worst


def _cpu(cmd: list[str], cwd: Path) -> float:
    """CPU seconds (user + system) of a child process."""
    before = children_cpu()
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {res.stderr.strip().splitlines()[-1:]}")
    return children_cpu() - before


def single_run(repeat: int = 5) -> list[tuple[str, str, str]]:
    """CPU of ``python -m pipeline plant=g1 method=vrft`` against the hand-written script that does
    the same job (:mod:`pipeline.tools.handwritten`), interleaved, medians of ``repeat``; and where
    the run's CPU goes (imports, by ``-X importtime``; the stages, from its summary)."""
    import json

    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        hand = [sys.executable, "-m", "pipeline.tools.handwritten", str(cwd / "hand")]
        runs = {"default (with the prediction)": [sys.executable, "-m", "pipeline", "plant=g1", "method=vrft"],
                "validate.predictor=none": [sys.executable, "-m", "pipeline", "plant=g1", "method=vrft",
                                            "validate.predictor=none"]}
        _cpu(hand, cwd)
        _cpu(runs["validate.predictor=none"], cwd)  # (both stores exist before the clock starts)
        times: dict[str, list[float]] = {"hand": [], **{k: [] for k in runs}}
        for _ in range(repeat):
            times["hand"].append(_cpu(hand, cwd))
            for label, cmd in runs.items():
                times[label].append(_cpu(cmd, cwd))
        res = subprocess.run([sys.executable, "-X", "importtime", *runs["default (with the prediction)"][1:]],
                             cwd=cwd, capture_output=True, text=True)
        summary = json.loads(sorted(cwd.glob("outputs/runs/*/*/summary.json"))[-1].read_text())
    imports = sum(int(line.split("|")[1]) for line in res.stderr.splitlines()
                  if line.startswith("import time:") and line.split("|")[2].startswith(" ") and
                  not line.split("|")[2].startswith("  ") and line.split("|")[1].strip().isdigit()) / 1e6
    hand_cpu = statistics.median(times["hand"])
    rows = [("hand-written script (experiment, VRFT, validation, 3 plots, MLflow run), CPU", f"{hand_cpu:.2f} s", "")]
    for label in runs:
        cpu = statistics.median(times[label])
        rows.append((f"`python -m pipeline plant=g1 method=vrft`, {label}, CPU",
                     f"{cpu:.2f} s = {cpu / hand_cpu:.2f}× the script", "≤ 1.15×"))
    m = summary["metrics"]
    stages = {k: m.get(f"{k}_time_s", 0.0) for k in ("acquire", "tune", "validate", "predict")}
    rest = statistics.median(times["default (with the prediction)"]) - imports - sum(
        stages[k] for k in ("acquire", "tune", "validate"))
    rows.append(("where the default run's CPU goes", f"imports {imports:.2f} s; acquire {stages['acquire']:.3f} s, "
                 f"tune {stages['tune']:.3f} s, validate {stages['validate'] - stages['predict']:.3f} s + prediction "
                 f"{stages['predict']:.3f} s; the rest (Hydra, tracking, files, plots) {max(0.0, rest):.2f} s", ""))
    return rows


#: The runs whose prediction cost is measured: (label, overrides).
PREDICTION_CASES = (
    ("VRFT, square wave (periodic)", ["plant=g1", "plant.delay_s=0.2", "plant.noise_std=0.002", "data=square",
                                      "data.period=20", "data.duration=40", "controller=pi",
                                      "acquire.initial_params={KP: 0.14, KI: 0.11}", "method=vrft",
                                      "method.reference_model={num: [1], den: [1.5, 1]}"]),
    ("VRFT, open-loop PRBS (output-error model)", ["plant=g1", "plant.noise_std=0.002", "data=prbs", "data.hold=50",
                                                   "data.duration=40", "acquire.loop=open", "method=vrft",
                                                   "method.reference_model={num: [1], den: [1, 2, 1]}"]),
    ("V-Tiger, G1 step (virtual response)", ["plant=g1", "method=vtiger", "data.duration=60"]),
    ("M-VRFT-D, USM Case 1 (output-error model)", ["plant=usm_load", "method=mvrft_d"]),
)


def prediction_cost(repeat: int = 3) -> list[tuple[str, str, str]]:
    """The data-based prediction's time against the run's tune + validate time without it."""
    import numpy as np

    rows = []
    for label, overrides in PREDICTION_CASES:
        run = config.load([*overrides, "tracking.enabled=false", "validate.predictor=none"])
        comps, acq = run.components, run.settings.acquire
        ctl = make_controller(comps.controller_factory, comps.plant.sample_time)
        th0 = ctl.check_theta(acq.initial_params, key=acq.initial_params_key)
        raw = acquire(comps.plant, comps.source, ctl, th0, acq, comps.streams)
        data = prefilter(raw, comps.prefilter)
        m = comps.method.reference_tf(raw.ts)
        base, pred = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = tune_offline(comps.method, comps.solver, data, ctl, th0, None)
            validate(comps.plant, raw, data, res, m, comps.streams)
            base.append(time.perf_counter() - t0)
            pred.append(predict(comps.method, data, res, "auto", comps.streams.prediction(), th0)[1])
        b, p = float(np.median(base)), float(np.median(pred))
        rows.append((f"prediction, {label}", f"{p * 1e3:.0f} ms = {100 * p / b:.0f} % of tune + validate "
                                             f"({b * 1e3:.0f} ms)", "≤ 20 %"))
    return rows


#: What each benchmark costs on a 2-core machine, roughly (stated before it runs).
DURATION = {"vrft": "10 s", "end_to_end": "30 s", "single_run": "1 min", "mvrft_d": "1 min", "table1": "3 min",
            "vtiger": "2 min", "frit_rls": "20 s", "loops": "10 s",
            "prediction": "30 s", "device": "1 min (real time, against the emulator)",
            "launchers": "20-30 min (200 jobs on 3 launchers, twice on 2 of them)"}

BENCHMARKS: list[tuple[str, Callable[[], list[tuple[str, str, str]]], bool]] = [
    ("vrft", vrft_scaling, False),
    ("end_to_end", end_to_end, True),
    ("single_run", single_run, True),
    ("mvrft_d", mvrft_d_case1, False),
    ("table1", table1_sweep, True),
    ("vtiger", vtiger_nine, False),
    ("frit_rls", frit_rls_online, False),
    ("loops", nonlinear_loops, False),
    ("prediction", prediction_cost, False),
    ("device", device_sessions, False),
    ("launchers", launcher_overhead, True),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ddtune-bench", description="print benchmark figures")
    ap.add_argument("--quick", action="store_true", help="skip the subprocess (end-to-end) figures")
    ap.add_argument("--only", nargs="*", help=f"run only these: {', '.join(b[0] for b in BENCHMARKS)}")
    ap.add_argument("--jobs", type=int, default=200, help="size of the launchers' seed study (default 200)")
    ap.add_argument("--launchers", nargs="*", help=f"the seed study's launchers (default all: "
                                                   f"{', '.join(n.split(' ')[0] for n in LAUNCHERS)})")
    args = ap.parse_args(argv)
    chosen = [(name, fn) for name, fn, slow in BENCHMARKS
              if not (args.only and name not in args.only) and not (args.quick and slow)]
    print("benchmarks: " + ", ".join(f"{name} (~{DURATION[name]})" for name, _ in chosen)
          + "; every figure prints as it is measured", file=sys.stderr, flush=True)
    print("| figure | value | target |\n|---|---|---|")
    failed = []
    for name, fn in chosen:
        try:  # (one benchmark's failure is its row; the others still run)
            rows = fn(jobs=args.jobs, only=args.launchers) if name == "launchers" else fn()
        except Exception as err:  # noqa: BLE001 - reported, and the exit status says so
            failed.append(name)
            rows = [(f"{name} benchmark", f"not measured: {one_line(err)}", "")]
        for row in rows:
            print("| " + " | ".join(row) + " |", flush=True)
    if failed:
        print(f"error: the {', '.join(failed)} benchmark{'s' if len(failed) > 1 else ''} failed (in the table)",
              file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

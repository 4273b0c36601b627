"""Regression harness for refactors: every param and metric of a fixed set of runs and sweeps,
recorded before a change and compared after it.

    python tests/regression_harness.py record before.json          # on the code before the change
    python tests/regression_harness.py record after.json           # on the code after it
    python tests/regression_harness.py compare before.json after.json

It drives the command line only (``python -m pipeline ...`` in a fresh folder, one embedded MLflow
store), so it runs on any version of the code. For every job it keeps the ``summary.json`` (status,
error, verdict, reasons, params, initial params, metrics, notes), the MLflow run (name, params,
metrics, the tags a user reads) and the lines the run printed; for every sweep also its parent run
and its table. Wall-time figures, run ids, the folder it ran in and timestamps are left out or
normalised; everything else must be identical, to the last digit. ``compare`` prints each
difference and exits 1 if there is one.

``--only LABEL ...`` records a subset (quick checks while refactoring).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

#: Single runs: (label, overrides). The README's single runs, the presets of each paper and a few
#: runs that fail on bad input (their one-line errors are part of the behaviour).
SINGLES: tuple[tuple[str, list[str]], ...] = (
    ("main_job", []),
    ("tf", ["plant=tf", "plant.num=[2]", "plant.den=[10,7,1]"]),
    ("recorded", ["plant=recorded", "plant.path=examples/g1_step.csv"]),
    ("g4_fail_on", ["plant=g4", "data.duration=60", "fail_on=[unstable]"]),
    ("predict_square", ["plant=g1", "plant.delay_s=0.2", "plant.noise_std=0.002", "data=square", "data.period=20",
                        "data.duration=40", "controller=pi", "acquire.initial_params={KP: 0.14, KI: 0.11}",
                        "method=vrft", "method.reference_model={num: [1], den: [1.5, 1]}"]),
    ("g4_pd", ["plant=g4", "controller=pd", "data.duration=60"]),
    ("tf_discrete", ["plant=tf", "plant.num=[0.1]", "plant.den=[1,-0.9]", "plant.ts=0.01", "controller=pi",
                     "acquire.initial_params={KP:1,KI:1}", "method.reference_model={num:[0.2],den:[1,-0.8],ts:0.01}"]),
    ("g2_iv_repeat", ["plant=g2", "plant.noise_std=0.02", "acquire.loop=open", "data=prbs", "method.instrument=repeat"]),
    ("g2_iv_arx", ["plant=g2", "plant.noise_std=0.02", "acquire.loop=open", "data=prbs", "method.instrument=arx",
                   "method.arx_order=3"]),
    ("g1_pi", ["plant=g1", "controller=pi", "acquire.initial_params={KP:0.4,KI:0.2}"]),
    ("g1_bounds", ["plant=g1", "method.bounds={lb:{KP:0,KI:0,KD:0}}"]),
    ("g1_none", ["plant=g1", "method=none", "method.params={KP:0.3,KI:0.2,KD:0.1}"]),
    ("g1_vtiger", ["plant=g1", "method=vtiger", "method.bounds={lb:[0,0,0],ub:[1.2,0.76,0]}"]),
    ("g2_file", ["plant=g2", "data=file", "data.path=examples/g1_step.csv"]),
    ("g1_tustin", ["plant=g1", "method.reference_model={num:[1],den:[1,1],discretisation:tustin}"]),
    ("frit_rls_1dof", ["experiment=frit_rls_1dof"]),
    ("frit_rls_2dof", ["experiment=frit_rls_2dof"]),
    ("vtiger_dc_motor", ["experiment=vtiger_dc_motor"]),
    ("usm_frit", ["plant=usm_load", "method=frit"]),
    ("usm_frit_ls", ["plant=usm_load", "method=frit_ls"]),
    ("usm_vrft_d", ["plant=usm_load", "method=vrft_d"]),
    ("g1_fir", ["plant=g1", "controller=fir", "acquire.initial_params=null", "acquire.loop=open", "data=prbs"]),
    ("g1_repeats", ["plant=g1", "plant.noise_std=0.01", "acquire.repeats=3", "validate.repeats=2",
                    "method.prefilter=[average_repeats]"]),
    ("g1_parametric", ["plant=g1", "plant.noise_std=0.002", "data=prbs", "data.duration=40",
                       "validate.predictor=parametric"]),
    ("g1_spectral", ["plant=g1", "plant.noise_std=0.002", "data=prbs", "data.duration=40",
                     "validate.predictor=spectral"]),
    ("bad_repeats", ["plant=g1", "acquire.repeats=0"]),
    ("bad_improper", ["plant=tf", "plant.num=[1,2,3]", "plant.den=[1,1]"]),
    ("bad_predictor", ["plant=g1", "validate.predictor=magic"]),
    ("bad_file", ["plant=recorded", "plant.path=missing.csv"]),
    ("bad_warmup", ["plant=g1", "acquire.warmup_s=-1"]),
)

#: Sweeps (basic launcher: the jobs one after another, so that the numbers cannot depend on timing).
SWEEPS: tuple[tuple[str, list[str]], ...] = (
    ("sweep_tf", ["plant=tf", "plant.num=[2]", "plant.den=[10,7,1]", "plant.noise_std=0.01", "seed=0,1",
                  "controller=pi,pid"]),
    ("sweep_white_noise", ["plant=g2", "data=white_noise", "acquire.loop=open", "plant.noise_std=0.05", "data.seed=7",
                           "seed=0,1,2"]),
    ("sweep_table1", ["experiment=table1"]),
    ("sweep_vtiger", ["experiment=vtiger_g1_g9"]),
    ("sweep_g1_g4", ["plant=g1,g2,g3,g4"]),
)

#: Metrics that are wall times (they differ from run to run).
TIMED = re.compile(r"(_time_s|realtime_factor)$")
#: Tags a user reads in the MLflow UI (the others are process ids, hosts, paths, commits).
TAGS = re.compile(r"^(status|error|verdict|criterion|choice\..*|mlflow\.note\.content|mlflow\.runName|"
                  r"mlflow\.parentRunId|sweep\.overrides|sweep\.failed_jobs|job\.overrides)$")


def normalise(value: Any, root: str) -> Any:
    """Paths of the run's folder, run ids and timestamps replaced by placeholders."""
    if isinstance(value, dict):
        return {k: normalise(v, root) for k, v in value.items()}
    if isinstance(value, list):
        return [normalise(v, root) for v in value]
    if isinstance(value, str):
        value = value.replace(root, "<root>")
        value = re.sub(r"%27[0-9a-f]{32}%27", "%27<run-id>%27", value)  # (in a sweep's link: quoted for a URL)
        value = re.sub(r"\b[0-9a-f]{32}\b", "<run-id>", value)
        value = re.sub(r"\d{4}-\d{2}-\d{2}/\d{2}-\d{2}-\d{2}(-\d+)?", "<time>", value)
        return re.sub(r"experiments/\d+", "experiments/<id>", value)
    return value


def _summary(path: Path) -> dict[str, Any]:
    doc = json.loads(path.read_text())
    doc.pop("mlflow_run_id", None)
    doc["metrics"] = {k: v for k, v in (doc.get("metrics") or {}).items() if not TIMED.search(k)}
    return doc


def _mlflow(client, run_id: str | None) -> dict[str, Any] | None:
    if not run_id:
        return None
    run = client.get_run(run_id)
    tags = {k: v for k, v in run.data.tags.items() if TAGS.match(k)}
    if "mlflow.parentRunId" in tags:
        tags["mlflow.parentRunId"] = "<parent>"
    return {"status": run.info.status, "params": dict(run.data.params),
            "metrics": {k: v for k, v in run.data.metrics.items() if not TIMED.search(k)}, "tags": tags}


#: A log line (Hydra's format): its time, logger and wall-time figures are not behaviour.
LOG_LINE = re.compile(r"^\[[^\]]+\]\[([^\]]+)\](?:\[(\w+)\] -)? (.*)$")


def _printed(res: subprocess.CompletedProcess) -> dict[str, Any]:
    lines = [line for line in res.stdout.splitlines() if line.strip()]
    errors = [line for line in res.stderr.splitlines() if line.startswith(("error:", "warning:"))]
    return {"exit": res.returncode, "stdout": lines, "stderr": errors}


def canonical(snapshot: dict[str, Any]) -> dict[str, Any]:
    """What is compared: the printed lines without the log's INFO lines, and its warnings and errors
    without their time and logger (a module that moves renames its logger)."""
    out = json.loads(json.dumps(snapshot))
    for entry in out.values():
        kept = []
        for line in entry["printed"]["stdout"]:
            m = LOG_LINE.match(line)
            if m is None:
                kept.append(line)
            elif m.group(2) in ("WARNING", "ERROR"):
                kept.append(f"{m.group(2)}: {m.group(3)}")
        entry["printed"]["stdout"] = kept
    return out


def record(out: Path, only: list[str] | None = None) -> dict[str, Any]:
    """Run every case in a fresh folder and return (and write) its snapshot."""
    from mlflow.tracking import MlflowClient

    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.setdefault("PYTHONHASHSEED", "0")
    snapshot: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="ddtune-regression-") as tmp:
        cwd = Path(tmp)
        root = str(cwd.resolve())
        subprocess.run(["cp", "-r", str(ROOT / "examples"), str(cwd / "examples")], check=True)
        cases = [(label, ov, False) for label, ov in SINGLES] + [(label, ov, True) for label, ov in SWEEPS]
        for label, overrides, sweep in cases:
            if only and label not in only:
                continue
            folder = f"outputs/regression/{label}"
            cmd = [sys.executable, "-m", "pipeline", *(["-m"] if sweep else []), *overrides,
                   f"hydra.{'sweep' if sweep else 'run'}.dir={folder}"]
            print(f"{label}: {' '.join(cmd[2:])}", file=sys.stderr, flush=True)
            res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=1800)
            client = MlflowClient(f"sqlite:///{cwd / 'outputs' / 'mlflow.db'}")
            entry: dict[str, Any] = {"printed": _printed(res)}
            summaries = sorted((cwd / folder).glob("**/summary.json"))
            jobs = {}
            for path in summaries:
                doc = json.loads(path.read_text())
                jobs[str(path.parent.relative_to(cwd / folder)) or "."] = {
                    "summary": _summary(path), "mlflow": _mlflow(client, doc.get("mlflow_run_id"))}
            entry["jobs"] = jobs
            if sweep:
                sweep_dir = str((cwd / folder).resolve())
                exp = client.get_experiment_by_name("ddtune")
                parents = client.search_runs([exp.experiment_id], filter_string=f"tags.`sweep.dir` = '{sweep_dir}' "
                                                                                "and tags.`sweep.overrides` != ''")
                entry["parent"] = [_mlflow(client, p.info.run_id) for p in parents
                                   if "mlflow.parentRunId" not in p.data.tags]
                table = cwd / folder / "summary.md"
                entry["table"] = table.read_text() if table.exists() else None
            snapshot[label] = normalise(entry, root)
    out.write_text(json.dumps(snapshot, indent=1, sort_keys=True) + "\n")
    jobs = sum(len(e["jobs"]) for e in snapshot.values())
    print(f"recorded {len(snapshot)} cases, {jobs} jobs, to {out}", file=sys.stderr)
    return snapshot


def differences(a: Any, b: Any, where: str = "") -> list[str]:
    """Every place where two snapshots differ, as ``path: before != after`` lines."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            here = f"{where}.{k}" if where else str(k)
            if k not in a:
                out.append(f"{here}: only after ({_short(b[k])})")
            elif k not in b:
                out.append(f"{here}: only before ({_short(a[k])})")
            else:
                out.extend(differences(a[k], b[k], here))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {_short(a)} != {_short(b)}"]


def _short(v: Any, limit: int = 300) -> str:
    text = json.dumps(v, sort_keys=True) if not isinstance(v, str) else v
    return text if len(text) <= limit else text[:limit] + "…"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tests/regression_harness.py", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="verb", required=True)
    rec = sub.add_parser("record", help="run every case and write its snapshot")
    rec.add_argument("out", type=Path)
    rec.add_argument("--only", nargs="*", help="labels of the cases to run (default: all)")
    cmp_ = sub.add_parser("compare", help="print the differences of two snapshots (exit 1 if any)")
    cmp_.add_argument("before", type=Path)
    cmp_.add_argument("after", type=Path)
    args = ap.parse_args(argv)
    if args.verb == "record":
        record(args.out, args.only)
        return 0
    before, after = (canonical(json.loads(p.read_text())) for p in (args.before, args.after))
    found = differences(before, after)
    for line in found:
        print(line)
    jobs = sum(len(e["jobs"]) for e in before.values())
    print(f"{len(found)} difference(s) over {len(before)} cases, {jobs} jobs", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())

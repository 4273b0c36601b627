"""Read runs back from MLflow into a pandas table (``ddtune-report``, or ``python -m pipeline.tools.report``).

    ddtune-report                       # every finished run, grouped by choices
    ddtune-report --sweep latest        # the jobs of the latest sweep
    ddtune-report --by plant method --csv table.csv
    ddtune-report table1 --sweep latest   # a paper's layout (pipeline.tools.paper_tables)

Rows are grouped by the ``choice.<group>`` tags (mean over the runs of a group, e.g. seeds); columns
are the run count, the verdicts, every metric and every tuned parameter. A run whose verdict is
``unstable`` is counted in ``runs`` and ``verdicts`` and left out of the statistics (its J and step
figures describe a diverging loop, and one of them would swamp a mean). Paper-layout tables build on
:func:`runs_frame` and :func:`table`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from pipeline.config.schema import TrackingSettings
from pipeline.record.console import markdown_table
from pipeline.record.links import runs_url
from pipeline.tools import output_path
from pipeline.tools.paper_tables import KINDS, LAYOUTS, hint
from pipeline.tracking.store import (
    DEFAULT_EXPERIMENT,
    bound_http_retries,
    check_store,
    db_path,
    resolve_uri,
    store_lock,
)


def runs_frame(uri: str | None = None, experiment: str = DEFAULT_EXPERIMENT, sweep: str | None = None,
               status: str | None = "FINISHED", kind: str | None = None) -> pd.DataFrame:
    """One row per job run: ``choice.*`` tags, ``metrics.*``, ``params.*`` and run info.

    Parameters
    ----------
    uri : str, optional
        Tracking URI (default: ``MLFLOW_TRACKING_URI`` or the embedded store under ./outputs).
    sweep : str, optional
        Only the jobs of a sweep: its parent run id, its folder (``outputs/multirun/<date>/<time>``),
        or ``latest`` for the most recent sweep (of the layout ``kind``, when given).
    status : str, optional
        Keep runs with this status (None: all).
    kind : str, optional
        A paper layout (``table1``, ``vtiger``): ``latest`` is the latest sweep whose jobs it can show.
    """
    import mlflow

    uri = uri or resolve_uri(TrackingSettings(), os.getcwd())[0]
    bound_http_retries()
    try:
        with store_lock(uri):
            if (db := db_path(uri)) is not None:
                if not db.exists():
                    raise SystemExit(f"error: no MLflow store at {db} (run the pipeline first, or give --uri)")
                check_store(db)
            client = mlflow.tracking.MlflowClient(tracking_uri=uri)
            exp = client.get_experiment_by_name(experiment)
    except SystemExit:
        raise
    except Exception as err:  # noqa: BLE001 - one line, never a traceback
        raise SystemExit(f"error: the MLflow store {uri} cannot be read: {' '.join(str(err).split())[:300]}") from None
    if exp is None:
        raise SystemExit(f"error: no MLflow experiment {experiment!r} at {uri}")
    df = _search_runs(uri, exp.experiment_id)
    if df.empty:
        return df
    parent_col = "tags.mlflow.parentRunId"
    is_parent = df["tags.sweep.overrides"].notna() if "tags.sweep.overrides" in df else pd.Series(False, index=df.index)
    if sweep:
        if sweep == "latest":
            return _latest_sweep(df, is_parent, status, kind)
        folder = Path(sweep).expanduser()
        if folder.is_dir() and "tags.sweep.dir" in df:  # (a sweep's folder: its jobs, by the folder they name)
            df = df[(df["tags.sweep.dir"] == str(folder.resolve())) & ~is_parent]
        elif parent_col not in df:
            return df.iloc[0:0]
        else:
            df = df[df[parent_col] == sweep]
    else:
        df = df[~is_parent]
    if status:
        df = df[df["status"] == status]
    return df.reset_index(drop=True)


def _search_runs(uri: str, experiment_id: str) -> pd.DataFrame:
    """``mlflow.search_runs`` (paged) on ``uri``, leaving the process's tracking URI as it was
    (MLflow's setter also sets MLFLOW_TRACKING_URI, which later runs in this process would follow)."""
    import mlflow

    before_env, before = os.environ.get("MLFLOW_TRACKING_URI"), mlflow.get_tracking_uri()
    mlflow.set_tracking_uri(uri)
    try:
        return mlflow.search_runs([experiment_id], max_results=100000)
    finally:
        mlflow.set_tracking_uri(before)
        if before_env is None:
            os.environ.pop("MLFLOW_TRACKING_URI", None)
        else:
            os.environ["MLFLOW_TRACKING_URI"] = before_env


def ui_url(uri: str | None, experiment: str, sweep: str) -> str:
    """The classic runs view filtered to a sweep's jobs (``--ui``)."""
    jobs = runs_frame(uri, experiment, sweep, status=None)
    if jobs.empty or "tags.sweep.dir" not in jobs:
        raise SystemExit(f"error: --sweep {sweep}: no runs of that sweep")
    folder = jobs["tags.sweep.dir"].dropna().iloc[0]
    return runs_url(uri or resolve_uri(TrackingSettings(), os.getcwd())[0], str(jobs["experiment_id"].iloc[0]),
                    f"tags.`sweep.dir` = '{folder}'")


def _latest_sweep(df: pd.DataFrame, is_parent: pd.Series, status: str | None, kind: str | None = None
                  ) -> pd.DataFrame:
    """The jobs of the most recently started sweep (by its folder, so a sweep whose parent run could
    not be created is still found), of the layout ``kind`` if given (the latest Table-1 sweep, even
    when another sweep ran since); an error if it has no runs to show."""
    if "tags.sweep.dir" not in df or not df["tags.sweep.dir"].notna().any():
        raise SystemExit("error: --sweep latest: there is no sweep in the store")
    in_sweep = df["tags.sweep.dir"].notna()
    if kind in KINDS:
        shown = df.loc[in_sweep & ~is_parent & KINDS[kind](df), "tags.sweep.dir"]
        if shown.empty:
            raise SystemExit(f"error: --sweep latest: no sweep in the store has {kind} jobs ({hint(kind)})")
        in_sweep &= df["tags.sweep.dir"].isin(set(shown))
    started = df[in_sweep].groupby("tags.sweep.dir")["start_time"].min()
    latest = started.idxmax()
    jobs = df[(df["tags.sweep.dir"] == latest) & ~is_parent]
    if status:
        jobs = jobs[jobs["status"] == status]
    if jobs.empty:
        raise SystemExit(f"error: --sweep latest: the latest sweep ({latest}) has no "
                         f"{'finished ' if status == 'FINISHED' else ''}runs")
    return jobs.reset_index(drop=True)


#: Metrics shown first, in this order; the others follow alphabetically, then the tuned parameters.
FIRST = ("J", "J0", "J0_track", "overshoot_pct", "settling_time_s", "rise_time_s", "gain_margin_db",
         "phase_margin_deg", "closed_loop_stable", "u_rms", "u_peak", "tune_time_s")
PARAM_ORDER = ("KP", "KI", "KD")


def ordered_columns(cols: Sequence[str]) -> list[str]:
    """Headline metrics first, then other metrics, then ``gain.*`` (KP, KI, KD first)."""
    cols = [c for c in cols if c != "best_cost"]
    params = [c for c in cols if c.startswith("gain.")]
    rest = [c for c in cols if c not in params]
    head = [c for c in FIRST if c in rest]
    tail = sorted(c for c in rest if c not in head)
    rank = {f"gain.{p}": i for i, p in enumerate(PARAM_ORDER)}
    params.sort(key=lambda c: (rank.get(c, len(rank)), c))
    return head + tail + params


#: Statistics a report can give per group of runs (``--stat``).
STATS = ("mean", "median", "std", "min", "max")


#: The metrics a default table shows (with the tuned parameters); ``--all`` shows every one.
HEADLINE = ("J", "J0", "overshoot_pct", "settling_time_s", "gain_margin_db", "phase_margin_deg")


def _numeric_if_possible(col: pd.Series) -> pd.Series:
    """Group keys that are all numbers sort as numbers (seed 10 after seed 9)."""
    values = pd.to_numeric(col, errors="coerce")
    return values if values.notna().all() else col


def table(df: pd.DataFrame, by: Sequence[str] | None = None, stat: str = "mean", everything: bool = False,
          metrics: Sequence[str] | None = None) -> pd.DataFrame:
    """Group runs by choice tags; ``stat`` (mean, median, std, min or max) of the headline metrics and
    the tuned parameters (``everything``: of every metric) over each group's runs that are not
    unstable, the run count and the verdicts. The spread of a seed sweep is ``stat="std"``;
    ``metrics`` names the columns to show instead (``virtual_error_max``, ``gain.KP``, …)."""
    if stat not in STATS:
        raise SystemExit(f"error: --stat: unknown statistic {stat!r}; choose {', '.join(STATS)}")
    if df.empty:
        return pd.DataFrame()
    choice_cols = [c for c in df.columns if c.startswith("tags.choice.")]
    if by:  # a config group (choice tag) or any config key (param), e.g. method.filter
        keys = [f"tags.choice.{b}" if f"tags.choice.{b}" in df.columns else f"params.{b}" for b in by]
    else:
        keys = [c for c in choice_cols if df[c].nunique(dropna=True) > 1]
    missing = [k.split(".", 1)[1] for k in keys if k not in df.columns]
    if missing:
        raise SystemExit(f"error: --by: no config group or key {', '.join(missing)} in the runs")
    metric_cols = [c for c in df.columns if c.startswith("metrics.")]
    values = df[metric_cols].apply(pd.to_numeric, errors="coerce")
    values.columns = [c[len("metrics."):] for c in metric_cols]
    values = values.dropna(axis=1, how="all")
    if metrics:
        unknown = [m for m in metrics if m not in values.columns]
        if unknown:
            raise SystemExit(f"error: --metrics: no metric {', '.join(unknown)} in the runs (they have "
                             f"{', '.join(sorted(values.columns)[:40])})")
        values = values[list(metrics)]
    else:
        if not everything:
            values = values[[c for c in values.columns if c in HEADLINE or c.startswith("gain.")]]
        values = values[ordered_columns(values.columns)]
    verdicts = df["tags.verdict"].fillna("-") if "tags.verdict" in df else pd.Series("-", index=df.index)
    if "status" in df:  # (with --include-failed: a killed, failed or running run is that, never a result)
        verdicts = verdicts.where(df["status"] == "FINISHED", df["status"].str.lower())
    values = values.mask(verdicts == "unstable")  # (counted, never averaged)
    if not keys:
        out = values.agg(stat).to_frame().T
        out.insert(0, "runs", len(df))
        out.insert(1, "verdicts", _verdicts(verdicts))
        return out
    names = [k.split(".", 2)[-1] if k.startswith("tags.choice.") else k[len("params."):] for k in keys]
    group_keys = df[keys].fillna("-").set_axis(names, axis=1).apply(_numeric_if_possible)
    grouped = pd.concat([group_keys, values], axis=1)
    out = grouped.groupby(names, sort=True).agg(stat)
    out.insert(0, "runs", grouped.groupby(names, sort=True).size())
    out.insert(1, "verdicts", pd.concat([group_keys, verdicts.rename("v")], axis=1).groupby(names, sort=True)["v"]
               .agg(_verdicts))
    return out.reset_index()


def _verdicts(v: pd.Series) -> str:
    """``improved×3, unstable×1``."""
    counts = v.value_counts()
    return ", ".join(f"{k}×{n}" for k, n in counts.items())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ddtune-report", description=__doc__.splitlines()[0])
    ap.add_argument("layout", nargs="?", default="runs",
                    help="runs (default: grouped by choices) or a paper layout: table1, vtiger")
    ap.add_argument("--uri", help="tracking URI (default: $MLFLOW_TRACKING_URI or ./outputs/mlflow.db)")
    ap.add_argument("--experiment", default=DEFAULT_EXPERIMENT)
    ap.add_argument("--sweep", help="a sweep's parent run id, its folder, or 'latest' (of the layout's kind)")
    ap.add_argument("--by", nargs="*", help="choice groups to group by (default: those that vary)")
    ap.add_argument("--stat", default="mean", choices=STATS, help="statistic per group of runs (default: mean)")
    ap.add_argument("--all", action="store_true", help="every metric, not only J, J0, step figures and margins")
    ap.add_argument("--metrics", nargs="+", help="only these metrics, in this order (e.g. virtual_error_max gain.KP)")
    ap.add_argument("--include-failed", action="store_true", help="include failed and running runs")
    ap.add_argument("--csv", type=Path, help="write the table to this CSV file (a bare name: into outputs/)")
    ap.add_argument("--ui", action="store_true",
                    help="print the MLflow UI's URL of the sweep's runs (--sweep, default the latest) instead")
    args = ap.parse_args(argv)
    if args.ui:
        print(ui_url(args.uri, args.experiment, args.sweep or "latest"))
        return 0
    df = runs_frame(args.uri, args.experiment, args.sweep, status=None, kind=args.layout)
    if not args.include_failed and not df.empty:
        left = df[df["status"] != "FINISHED"]
        if len(left):
            counts = ", ".join(f"{n} {k.lower()}" for k, n in left["status"].value_counts().items())
            print(f"left out: {counts} run(s), which are not results (--include-failed lists them)", file=sys.stderr)
        df = df[df["status"] == "FINISHED"].reset_index(drop=True)
    if df.empty:
        where = f"the sweep {args.sweep}" if args.sweep else f"experiment {args.experiment!r}"
        raise SystemExit(f"error: no {'' if args.include_failed else 'finished '}runs in {where} to report")
    if args.layout != "runs":
        if args.layout not in LAYOUTS:
            raise SystemExit(f"error: unknown layout {args.layout!r}; choose runs or {', '.join(LAYOUTS)}")
        tables = LAYOUTS[args.layout](df)
    else:
        tables = (table(df, args.by, args.stat, everything=args.all, metrics=args.metrics),)
    for i, out in enumerate(tables):
        if args.csv:
            path = output_path(args.csv if i == 0 else args.csv.with_name(f"{args.csv.stem}_{i + 1}{args.csv.suffix}"))
            out.to_csv(path, index=False)
            print(f"wrote {len(out)} rows to {path}", file=sys.stderr)
        print(markdown_table(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

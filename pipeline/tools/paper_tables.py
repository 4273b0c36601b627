"""Paper-layout tables built on :func:`pipeline.tools.report.runs_frame`.

``table1``: Table 1 of the M-VRFT-D paper (J0¹ = Σ(y0 − r)², J0² = Σ(y0 − M r)² and J = Σ(y − M r)²
per method and case), each cell "simulated (paper)", and the tuned gains and â per case and method.
"""

from __future__ import annotations

import pandas as pd

#: Table 1 of the M-VRFT-D paper as published (the hardware's figures).
PAPER_TABLE1 = {
    "J0¹": [8151.0, 8151.0, 8151.0, 7374.4, 10591.0, 1386.7, 9780.0],
    "J0²": [7252.1, 7743.5, 6656.5, 6553.9, 9429.6, 1326.0, 8481.0],
    "VRFT": [326.2, 22.5, 5786.7, 118.3, 633.8, 650.4, 674.0],
    "M-VRFT": [780.3, 181.6, 389.1, 338.7, 1006.9, 132.0, 325.0],
    "M-VRFT-D": [82.2, 124.2, 142.7, 49.6, 139.0, 30.2, 62.4],
}
#: Case 1's tuned parameters as published (section 5.1).
PAPER_CASE1 = {"VRFT": [57.6561, 0.1452, 0.0], "M-VRFT": [103.9016, 0.1760, 2000.0],
               "M-VRFT-D": [33.5975, 0.0274, 175.7096, 30.9896]}
LABELS = {"vrft": "VRFT", "mvrft": "M-VRFT", "mvrft_d": "M-VRFT-D", "vrft_d": "VRFT-D", "frit": "FRIT",
          "frit_d": "FRIT-D", "frit_ls": "FRIT-LS"}


def _column(df: pd.DataFrame, name: str) -> pd.Series:
    return df[name] if name in df else pd.Series(None, index=df.index, dtype=object)


#: The jobs each layout shows (``--sweep latest`` with a layout is the latest sweep of such jobs)
#: and the preset that runs them.
KINDS = {"table1": lambda df: _column(df, "tags.choice.case").notna(),
         "vtiger": lambda df: _column(df, "tags.choice.method") == "vtiger"}
PRESETS = {"table1": "table1", "vtiger": "vtiger_g1_g9"}


def hint(kind: str) -> str:
    """How to get the runs a layout shows."""
    return f"run `python -m pipeline -m experiment={PRESETS[kind]}`"


def _case_number(v) -> int:
    s = str(v)
    return int(s[4:]) if s.startswith("case") else int(float(s))


def table1(df: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(performance table, gains table) from the runs of a Table-1 sweep."""
    if df.empty or "tags.choice.case" not in df:
        raise SystemExit(f"error: no runs with a case choice: {hint('table1')} first")
    df = df[KINDS["table1"](df)].copy()
    df["case_no"] = df["tags.choice.case"].map(_case_number)
    df["label"] = df["tags.choice.method"].map(lambda m: LABELS.get(m, m))
    cases = sorted(df["case_no"].unique())
    cols = [f"Case {c}" for c in cases]

    def cell(ours: float | None, paper: float | None) -> str:
        o = "–" if ours is None or pd.isna(ours) else f"{ours:.1f}"
        return o if paper is None else f"{o} ({paper:.1f})"

    rows = {}
    for name, metric in (("Initial exp. (J0¹)", "metrics.J0_track"), ("Initial exp. (J0²)", "metrics.J0")):
        per_case = df.groupby("case_no")[metric].mean() if metric in df else pd.Series(dtype=float)
        key = "J0¹" if "J0¹" in name else "J0²"
        rows[name] = [cell(per_case.get(c), PAPER_TABLE1[key][c - 1] if c <= 7 else None) for c in cases]
    order = [m for m in ("VRFT", "M-VRFT", "M-VRFT-D") if m in set(df["label"])] + \
        sorted(set(df["label"]) - {"VRFT", "M-VRFT", "M-VRFT-D"})
    for label in order:
        sub = df[df["label"] == label].groupby("case_no")["metrics.J"].mean() if "metrics.J" in df else {}
        paper = PAPER_TABLE1.get(label)
        rows[label] = [cell(sub.get(c) if len(sub) else None, paper[c - 1] if paper and c <= 7 else None)
                       for c in cases]
    perf = pd.DataFrame.from_dict(rows, orient="index", columns=cols)
    perf.index.name = "J: simulated (paper)"
    best = []
    for c in cases:
        sub = df[df["case_no"] == c].groupby("label")["metrics.J"].mean()
        best.append(sub.idxmin() if len(sub) else "–")
    perf.loc["lowest J"] = best

    param_cols = [c for c in ("metrics.gain.KP", "metrics.gain.KI", "metrics.gain.KD", "metrics.gain.a") if c in df]
    gains = df.groupby(["case_no", "label"])[param_cols].mean().reset_index()
    gains.columns = ["case", "method"] + [c.split(".")[-1] for c in param_cols]
    return perf.reset_index(), gains


def vtiger(df: pd.DataFrame) -> tuple[pd.DataFrame]:
    """Per plant: the ZN loop's figures (virtual, from the data), V-Tiger's virtual and true figures,
    the gains and the true margins (the V-Tiger paper, section 3)."""
    if df.empty:
        raise SystemExit(f"error: no runs: {hint('vtiger')} first")
    df = df[KINDS["vtiger"](df)]
    cols = {
        "ZN overshoot %": "metrics.initial_virtual_overshoot_pct",
        "ZN settling s": "metrics.initial_virtual_settling_time_s",
        "virtual overshoot %": "metrics.virtual_overshoot_pct", "true overshoot %": "metrics.overshoot_pct",
        "virtual settling s": "metrics.virtual_settling_time_s", "true settling s": "metrics.settling_time_s",
        "max |y - y_virtual|": "metrics.virtual_error_max", "GM dB": "metrics.gain_margin_db",
        "PM deg": "metrics.phase_margin_deg", "KP": "metrics.gain.KP", "KI": "metrics.gain.KI",
        "KD": "metrics.gain.KD", "tune s": "metrics.tune_time_s",
    }
    present = {k: v for k, v in cols.items() if v in df}
    out = df.groupby("tags.choice.plant")[list(present.values())].mean()
    out.columns = list(present)
    out.index.name = "plant"
    return (out.reset_index(),)


LAYOUTS = {"table1": table1, "vtiger": vtiger}


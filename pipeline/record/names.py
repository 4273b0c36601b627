"""What the MLflow UI shows of a run, so that runs compare without set-up: names from the choices,
short params for the choices, metrics that mean the same for every method, one-line descriptions
and provenance tags (the URLs of the UI: :mod:`pipeline.record.links`)."""

from __future__ import annotations

import functools
import getpass
import math
import os
import re
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pipeline.record.console import headline

#: The choices logged as short params (the compare page's plots and the group-by menu use them).
CHOICE_PARAMS = ("method", "plant", "data", "controller", "optimiser", "case", "experiment")
#: Significant digits of logged metrics: enough for every figure the papers print, short in a table.
DIGITS = 6
SEP = " · "
#: Param names MLflow's filter syntax reads as a keyword (``params.case = 'case3'`` is a request
#: error), logged under a name that filters without quoting.
PARAM_NAMES = {"case": "case_id"}


def param_name(key: str) -> str:
    """The logged name of the config key ``key`` (its first part renamed where MLflow's filter would fail)."""
    head, dot, rest = key.partition(".")
    return PARAM_NAMES.get(head, head) + dot + rest


def rounded(value: float, digits: int = DIGITS) -> float:
    """``value`` to ``digits`` significant digits (non-finite values unchanged)."""
    if value == 0 or not math.isfinite(value):
        return value
    return round(value, digits - 1 - int(math.floor(math.log10(abs(value)))))


def _short_key(key: str) -> str:
    return key.rsplit(".", 1)[-1].lstrip("+~")


def swept_part(key: str, value: str) -> str:
    """One swept choice in a run name: a group's option as it is (``case3``), a value with its key
    (``seed 0``, ``noise_std 0.01``)."""
    if "." not in key and not value.replace(".", "").replace("-", "").isdigit() and key != "seed":
        return value
    return f"{_short_key(key)} {value}"


def run_name(choices: Mapping[str, Any], swept: Mapping[str, str] | None = None, seed: Any = None) -> str:
    """A sweep's job: what differs between its jobs first, in the sweep's order, then the method and
    plant they share (``case3 · mvrft_d · usm_load``, unique in its first characters, where the UI
    cuts a long name); a single run: method, plant and data source (``mvrft_d · usm_load · sinusoid``)."""
    if swept:
        parts = [swept_part(k, v) for k, v in swept.items()]
        parts += [str(choices.get(k)) for k in ("method", "plant") if k not in swept]
        if "seed" not in swept and seed not in (None, 0):
            parts.append(f"seed {seed}")
    else:
        parts = [str(choices.get("method")), str(choices.get("plant")), str(choices.get("data"))]
        if choices.get("case"):
            parts.append(str(choices["case"]))
        if seed not in (None, 0):
            parts.append(f"seed {seed}")
    return SEP.join(p for p in parts if p and p != "None")[:250]


def sweep_name(axes: Mapping[str, list[str]], size: int, preset: str | None = None) -> str:
    """``table1: case × method, 21 jobs``."""
    head = preset or "sweep"
    keys = " × ".join(_short_key(k) for k in axes) or "one job"
    return f"{head}: {keys}, {size} job{'s' if size != 1 else ''}"[:250]


#: A node interpolation in a config value: ``${seed}``, ``${.x}``, ``${..data.duration}``.
_INTERPOLATION = re.compile(r"\$\{(\.*)([A-Za-z_][\w.]*)\}")


def changed_keys(raw: Mapping[str, str], typed: Sequence[str]) -> set[str]:
    """The keys of the flattened, unresolved config ``raw`` whose values differ from what the job's
    group choices compose to: the ``typed`` keys (and the keys under them), and every key whose
    value interpolates a changed one (``plant.seed: ${seed}`` of ``seed=3``), transitively.

    >>> sorted(changed_keys({"seed": "3", "plant.seed": "${seed}", "data.seed": "${seed}", "plant.a": "1"}, ["seed"]))
    ['data.seed', 'plant.seed', 'seed']
    """
    changed = {k for k in raw if any(k == t or k.startswith(t + ".") for t in typed)}
    refs = {}
    for key, value in raw.items():
        parent = key.split(".")[:-1]
        targets = []
        for dots, path in _INTERPOLATION.findall(str(value)):
            base = parent[: len(parent) - max(0, len(dots) - 1)] if dots else []
            targets.append(".".join([*base, path]))
        if targets:
            refs[key] = targets

    def touched(target: str) -> bool:  # (the key itself, a key under it, or one it lies under)
        return any(c == target or c.startswith(target + ".") or target.startswith(c + ".") for c in changed)

    grown = True
    while grown:
        grown = False
        for key, targets in refs.items():
            if key not in changed and any(touched(t) for t in targets):
                changed.add(key)
                grown = True
    return changed


def short_params(choices: Mapping[str, Any], values: Mapping[str, str], changed: set[str]) -> dict:
    """The choices as short params, then each flattened config value that differs from the composed
    defaults of these choices (``changed``: :func:`changed_keys`), without ``_target_`` paths,
    ``None`` values or tracking settings."""
    out = {param_name(k): str(choices[k]) for k in CHOICE_PARAMS if choices.get(k) not in (None, "")}
    for key, value in values.items():
        if (key.endswith("_target_") or value in ("None", "null") or key.startswith(("tracking.", "hydra."))
                or param_name(key) in out):
            continue
        if key in changed:
            out[param_name(key)] = value
    return out


def comparable_metrics(metrics: Mapping[str, float], params: Mapping[str, float], criterion: str | None,
                       cost: float | None) -> dict[str, float]:
    """Every metric rounded, the method's own criterion as ``J_criterion`` and the tuned gains as
    ``gain.<name>``."""
    out = {k: rounded(float(v)) for k, v in metrics.items() if v is not None}
    if cost is not None and math.isfinite(cost):
        out["J_criterion"] = rounded(float(cost))
    out.update({f"gain.{k}": rounded(float(v)) for k, v in params.items()})
    return out


def criterion_name(criterion: str | None) -> str:
    """The criterion's short name: ``J_V`` of ``J_V = mean((L u - C L e_bar)^2)``."""
    return (criterion or "").split("=")[0].split("(")[0].strip() or "cost"


def job_description(doc: Mapping[str, Any]) -> str:
    """One line: the verdict and J0 → J (or the error)."""
    if doc.get("status") != "ok":
        return f"{doc.get('status')}: {doc.get('error')}"
    head = headline(doc.get("metrics") or {})
    reasons = f" ({'; '.join(doc['reasons'])})" if doc.get("reasons") else ""
    return f"{doc.get('verdict')}{reasons}" + (f": {head}" if head else "")


def parent_description(command: str, axes: Mapping[str, list[str]], size: int, failures: list[tuple[str, str]],
                       table: str, results: Sequence[str] = ()) -> str:
    """The sweep's command, axes, job count, its results (the winner of each group, the best job),
    failed jobs and its summary table (markdown)."""
    lines = [f"`{command}`", "",
             f"{size} jobs over " + ", ".join(f"{k} ∈ {{{', '.join(v)}}}" for k, v in axes.items()), ""]
    if results:
        lines += [*(f"- {line}" for line in results), ""]
    lines += [f"failed jobs: {len(failures)}" + "".join(f"\n- {where}: {err}" for where, err in failures), ""]
    return "\n".join([*lines, table])[:60000]


def sweep_metrics(values: Sequence[tuple[str, float]], metric: str = "J") -> dict[str, float]:
    """The parent's metrics from (method, ``metric``) of the sweep's ranked jobs: the best, and the
    mean per method (a job without a method counts in the best only): ``best_J``, ``mean_J.vrft``;
    ``best_J_track`` for a sweep without a reference model."""
    if not values:
        return {}
    out = {f"best_{metric}": rounded(min(v for _, v in values))}
    for method in sorted({m for m, _ in values if m}):
        vals = [v for m, v in values if m == method]
        out[f"mean_{metric}.{method}"] = rounded(sum(vals) / len(vals))
    return out


@functools.lru_cache(maxsize=8)
def git_commit(folder: Path) -> str | None:
    """The commit checked out in ``folder`` (None outside a repository, or without git). Asked once
    per process: the code a process runs is the code it imported, so a later commit is not its own
    (and a sweep's worker does not start git for every job)."""
    try:
        res = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def provenance_tags(launcher: str | None) -> dict[str, str]:
    """Git commit of the project, the source name, the user and the launcher."""
    tags = {"mlflow.source.name": "python -m pipeline", "mlflow.source.type": "LOCAL",
            "launcher": launcher or "basic"}
    try:
        tags["mlflow.user"] = getpass.getuser()
    except Exception:  # noqa: BLE001 - no user name in some containers
        tags["mlflow.user"] = os.environ.get("USER", "unknown")
    commit = git_commit(Path(__file__).resolve().parents[2])
    if commit:
        tags["mlflow.source.git.commit"] = commit
    return tags

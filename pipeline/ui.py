"""What the MLflow UI shows of a run, so that runs compare without set-up: names from the choices,
short params for the choices, metrics that mean the same for every method, one-line descriptions,
provenance tags, and the URL of the classic runs view.

MLflow 3 opens an experiment in its GenAI view; ``?workflowType=machine_learning`` asks for the
classic runs table, where runs are grouped, sorted and compared.
"""

from __future__ import annotations

import getpass
import math
import os
import subprocess
from pathlib import Path
from typing import Any, Mapping
from urllib.parse import quote

#: The choices logged as short params (the compare page's plots and the group-by menu use them).
CHOICE_PARAMS = ("method", "plant", "data", "controller", "optimiser", "case", "experiment")
#: Significant digits of logged metrics: enough for every figure the papers print, short in a table.
DIGITS = 6
SEP = " · "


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
    """``mvrft_d · usm_load · case3 · seed 0``: method, plant, then the sweep's own axes (a single
    run: its data source), short and unique within a sweep."""
    parts = [str(choices.get("method")), str(choices.get("plant"))]
    if swept:
        parts += [swept_part(k, v) for k, v in swept.items() if k not in ("method", "plant")]
        if "seed" not in swept and seed not in (None, 0):
            parts.append(f"seed {seed}")
    else:
        parts.append(str(choices.get("data")))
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


def short_params(choices: Mapping[str, Any], values: Mapping[str, str], defaults: Mapping[str, str] | None,
                 typed: tuple[str, ...] = ()) -> dict:
    """The choices as short params, then each flattened config value that differs from the composed
    defaults of these choices (all of them when the defaults are unknown) or that was typed (a key
    in ``typed`` or under one), without ``_target_`` paths, ``None`` values or tracking settings."""
    out = {k: str(choices[k]) for k in CHOICE_PARAMS if choices.get(k) not in (None, "")}
    for key, value in values.items():
        if (key.endswith("_target_") or value in ("None", "null") or key.startswith(("tracking.", "hydra."))
                or key in out):
            continue
        if defaults is None or defaults.get(key) != value or any(key == t or key.startswith(t + ".") for t in typed):
            out[key] = value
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
    from pipeline.console import headline

    if doc.get("status") != "ok":
        return f"{doc.get('status')}: {doc.get('error')}"
    head = headline(doc.get("metrics") or {})
    reasons = f" ({'; '.join(doc['reasons'])})" if doc.get("reasons") else ""
    return f"{doc.get('verdict')}{reasons}" + (f": {head}" if head else "")


def parent_description(command: str, axes: Mapping[str, list[str]], size: int, failures: list[tuple[str, str]],
                       table: str) -> str:
    """The sweep's command, axes, job count, failed jobs and its summary table (markdown)."""
    lines = [f"`{command}`", "",
             f"{size} jobs over " + ", ".join(f"{k} ∈ {{{', '.join(v)}}}" for k, v in axes.items()), "",
             f"failed jobs: {len(failures)}" + "".join(f"\n- {where}: {err}" for where, err in failures), ""]
    return "\n".join(lines + [table])[:60000]


def sweep_metrics(rows: list[Mapping[str, Any]]) -> dict[str, float]:
    """The parent's metrics: the best J and the mean J per method over the sweep's finished jobs."""
    js = [(r.get("method"), r.get("J")) for r in rows if r.get("status") == "ok" and r.get("J") is not None]
    if not js:
        return {}
    out = {"best_J": rounded(min(j for _, j in js))}
    for method in sorted({m for m, _ in js if m}):
        vals = [j for m, j in js if m == method]
        out[f"mean_J.{method}"] = rounded(sum(vals) / len(vals))
    return out


def job_params(cfg: "DictConfig", choices: dict) -> dict[str, str]:
    """The run's params: its choices, and the config values that differ from what these choices
    compose to (the whole config stays in the ``.hydra`` artifact)."""
    from pipeline.compose import composed_defaults
    from pipeline.tracking import flatten

    from omegaconf import OmegaConf

    def values(node: "DictConfig") -> dict[str, str]:
        try:
            return flatten(OmegaConf.to_container(node, resolve=True))
        except Exception:  # noqa: BLE001 - a broken interpolation is the run's error; log what was typed
            return flatten(OmegaConf.to_container(node, resolve=False))

    key = tuple(sorted((k, str(v)) for k, v in choices.items()))
    if key not in _DEFAULTS:  # (one composition per worker and set of choices: a seed sweep composes once)
        defaults = composed_defaults(choices)
        _DEFAULTS[key] = None if defaults is None else values(defaults)
    try:
        from hydra.core.hydra_config import HydraConfig

        typed = tuple(k for k in (str(o).split("=", 1)[0].lstrip("+~") for o in HydraConfig.get().overrides.task
                                  if "=" in str(o)) if k not in choices and "@" not in k)  # (values, not groups)
    except Exception:  # noqa: BLE001 - outside a Hydra job: the differences alone
        typed = ()
    return short_params(choices, values(cfg), _DEFAULTS[key], typed)


#: The flattened defaults of each set of group choices this process has composed.
_DEFAULTS: dict[tuple, dict[str, str] | None] = {}


def swept_values(hc: Any) -> dict[str, str]:
    """The swept keys of this sweep's job and their values here, in the sweep's order."""
    from omegaconf import OmegaConf

    from pipeline.tracking import KEYS_ENV

    keys = [k for k in os.environ.get(KEYS_ENV, "").split(",") if k]
    given = dict(str(o).split("=", 1) for o in OmegaConf.to_container(hc.overrides.task, resolve=False)
                 if "=" in str(o))
    given = {k.lstrip("+~"): v for k, v in given.items()}
    return {k: given[k] for k in keys if k in given}


def git_commit(folder: Path) -> str | None:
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
    commit = git_commit(Path(__file__).resolve().parents[1])
    if commit:
        tags["mlflow.source.git.commit"] = commit
    return tags


def runs_url(uri: str, experiment_id: str | None, search: str | None = None) -> str:
    """The classic runs view of the experiment (a server's own URL, else mlflow ui's default)."""
    if not experiment_id:
        return ""
    base = uri.rstrip("/") if uri.startswith(("http://", "https://")) else "http://127.0.0.1:5000"
    url = f"{base}/#/experiments/{experiment_id}/runs?workflowType=machine_learning"
    if search:
        url += "&searchFilter=" + quote(search)
    return url

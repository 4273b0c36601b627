"""Entry point: ``python -m pipeline [group=option ...] [key=value ...]`` (``-m`` for sweeps), also
installed as the ``ddtune`` command."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from pipeline.config.context import config_dir
from pipeline.config.environment import PARENT_ENV, URI_ENV
from pipeline.job import run_job
from pipeline.tracking.store import client


@hydra.main(version_base="1.3", config_path=str(config_dir()), config_name="config")
def main(cfg: DictConfig) -> dict[str, Any]:
    return run_job(cfg)


def interrupted() -> None:
    """After SIGINT/SIGTERM: the sweep's parent run (its jobs mark themselves) is closed as KILLED,
    one line is printed, and the exit code is 130."""

    parent, uri = os.environ.get(PARENT_ENV), os.environ.get(URI_ENV)
    if parent and uri:
        with contextlib.suppress(Exception):  # (else the next launch closes it: its process is gone)
            client(uri).set_terminated(parent, status="KILLED")
    print("error: interrupted (SIGINT or SIGTERM): finished jobs keep their results; the runs that were "
          "running are marked KILLED", file=sys.stderr, flush=True)
    sys.exit(130)


def refused_override(args: list[str]) -> str | None:
    """The first command-line override that would make Hydra instantiate a callable the project does
    not offer, as one line naming its key; None if there is none. Hydra instantiates its callbacks
    before any of the project's code runs, so they are screened here: a ``_target_`` given on the
    command line (``plant._target_=builtins.dict``, ``validate.reference={_target_: builtins.open, ...}``)
    and any change of ``hydra.callbacks`` are refused; groups are chosen by option (``plant=g1``)."""
    for arg in args:
        key, eq, value = arg.partition("=")
        if not eq or key.startswith("-"):
            continue
        name = key.lstrip("+~")
        if name.split("@")[0].startswith("hydra.callbacks") or name.startswith("hydra/callbacks"):
            return f"{name}: the run's callbacks cannot be changed from the command line"
        if name.split(".")[-1] == "_target_" or "_target_" in value:
            return (f"{name}: a _target_ cannot be given on the command line (it would instantiate any "
                    "callable); choose a group option instead, e.g. plant=g1")
    return None


def refused_folder(args: list[str], cwd: Path) -> str | None:
    """A ``hydra.run.dir`` or ``hydra.sweep.dir`` override that would write a run over another: the
    launch folder itself (an empty value), or a folder that already holds a finished run's
    ``summary.json``. Hydra writes its ``.hydra/`` files there before any of the project's code runs,
    so the folder is screened here."""
    for arg in args:
        key, eq, value = arg.partition("=")
        key = key.lstrip("+")
        if not eq or key not in ("hydra.run.dir", "hydra.sweep.dir"):
            continue
        value = value.strip().strip("'\"")
        folder = (cwd / value).resolve()
        if not value or folder == cwd.resolve():
            return (f"{key}: the run's folder would be the launch folder {cwd}, where the next run overwrites this "
                    "one's files: give it a folder of its own (the default is outputs/runs/<date>/<time>)")
        if "${" not in value and folder.is_dir():
            done = [folder / "summary.json"] if key == "hydra.run.dir" else list(folder.glob("*/summary.json"))
            if any(f.is_file() for f in done):
                return (f"{key}: {folder} already holds a finished run (summary.json): a run never overwrites "
                        "another's results; choose a new folder")
    return None


def run() -> None:
    """``python -m pipeline`` and ``ddtune``: SIGTERM handled as SIGINT, both ending in :func:`interrupted`.
    Overrides that name a callable (:func:`refused_override`) or a folder that holds a run
    (:func:`refused_folder`) are refused first, with exit code 1."""
    refused = refused_override(sys.argv[1:]) or refused_folder(sys.argv[1:], Path.cwd())
    if refused:
        print(f"error: {refused}", file=sys.stderr, flush=True)
        sys.exit(1)

    def terminate(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    # SIGINT always stops a run (the safe input on a device, the run KILLED), also where it was
    # started with SIGINT ignored: a non-interactive shell starts `cmd &` so, and Python then keeps
    # ignoring it, so `kill -INT` of a device session from a script would go unheard.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    full = "HYDRA_FULL_ERROR" in os.environ  # (the user's: Hydra's own tracebacks)
    os.environ.setdefault("HYDRA_FULL_ERROR", "1")  # (Hydra raises its errors here, where they become one line)
    from hydra_plugins.ddtune_launcher._loader import in_hydras_main

    try:
        with in_hydras_main():
            main()
    except KeyboardInterrupt:
        interrupted()
    except Exception as err:
        if full:
            raise
        from pipeline.config.overrides import hydra_error

        print(f"error: {hydra_error(err, sys.argv[1:])}", file=sys.stderr, flush=True)
        sys.exit(1)
    finally:
        if not full:
            os.environ.pop("HYDRA_FULL_ERROR", None)


if __name__ == "__main__":
    run()

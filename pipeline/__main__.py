"""Entry point: ``python -m pipeline [group=option ...] [key=value ...]`` (``-m`` for sweeps)."""

import os
import warnings

import hydra
from omegaconf import DictConfig

import pipeline.resolvers  # noqa: F401 - ddtune.* resolvers of the configs

# conf/hydra/launcher/ray.yaml and submitit_local.yaml set the plugins' own configs of those names
# (their keys are checked against the plugins' schemas): Hydra says so in a deprecation warning.
warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/\w+' is validated against ConfigStore schema")




@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig):
    from pipeline.run import run_job

    return run_job(cfg)


def interrupted() -> None:
    """After SIGINT/SIGTERM: the sweep's parent run (its jobs mark themselves) is closed as KILLED,
    one line is printed, and the exit code is 130."""
    import sys

    from pipeline.tracking import PARENT_ENV, URI_ENV, _client

    parent, uri = os.environ.get(PARENT_ENV), os.environ.get(URI_ENV)
    if parent and uri:
        try:
            _client(uri).set_terminated(parent, status="KILLED")
        except Exception:  # noqa: BLE001 - the next launch closes it (its process is gone)
            pass
    print("error: interrupted (SIGINT or SIGTERM): finished jobs keep their results; the runs that were "
          "running are marked KILLED", file=sys.stderr, flush=True)
    sys.exit(130)


def run() -> None:
    import signal

    def terminate(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    try:
        main()
    except KeyboardInterrupt:
        interrupted()


if __name__ == "__main__":
    run()

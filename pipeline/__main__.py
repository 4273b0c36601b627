"""Entry point: ``python -m pipeline [group=option ...] [key=value ...]`` (``-m`` for sweeps)."""

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig):
    from pipeline.run import run_job

    return run_job(cfg)


if __name__ == "__main__":
    main()

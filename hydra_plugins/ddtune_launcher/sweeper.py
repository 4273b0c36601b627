"""``hydra/sweeper=ddtune`` (the pipeline's default): Hydra's basic sweeper, checking a batch by one
composition per shape of job instead of one per job.

Before it launches a batch, Hydra's sweeper composes every job's config in the launching process,
one after another, to catch a composition error early (a misspelt key, an unknown option), and the
launcher composes each job again where it runs. In a 200-job seed study that serial check is 200
compositions (0.2 s each) before the first job starts. Jobs that choose the same group options and
set the same keys compose alike (a value cannot make a plain YAML config fail to compose; an
interpolation can, so a value with ``${`` counts as its own shape): this sweeper composes one job of
each shape, so every error the full check would catch is still caught before any job runs.

Its launcher gets the sweep's config loader as :class:`~hydra_plugins.ddtune_launcher._loader.ShapeCachingConfigLoader`:
each process that runs jobs (this one, a joblib or Ray worker, a SLURM job) composes each shape once
and every further job of that shape from a copy (5 ms instead of 80–150 ms).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig

from hydra_plugins.ddtune_launcher._loader import ShapeCachingConfigLoader


class ShapeCheckedSweeper(BasicSweeper):
    """The basic sweeper; :meth:`validate_batch_is_legal` composes one job per shape, and every
    composition of the sweep's jobs reuses its shape's (see the module doc)."""

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        loader = ShapeCachingConfigLoader.of(hydra_context.config_loader)  # type: ignore[arg-type]
        super().setup(hydra_context=HydraContext(config_loader=loader, callbacks=hydra_context.callbacks),
                      task_function=task_function, config=config)

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        loader = self.hydra_context.config_loader if self.hydra_context is not None else None
        if loader is None:  # pragma: no cover - Hydra always gives the sweeper its context
            return super().validate_batch_is_legal(batch)
        is_group = lru_cache(maxsize=None)(lambda key: bool(loader.get_group_options(key)))
        shapes: dict[tuple[str, ...], Sequence[str]] = {}
        for overrides in batch:
            shapes.setdefault(job_shape(overrides, is_group), overrides)
        super().validate_batch_is_legal(list(shapes.values()))


def job_shape(overrides: Sequence[str], is_group) -> tuple[str, ...]:
    """The overrides with every plain value replaced by ``=``: ``plant=g1 seed=3`` → ``plant=g1``,
    ``seed=``. Group choices, ``+``/``~``/``@`` overrides and interpolated values are kept whole.

    >>> job_shape(["plant=g1", "seed=3"], lambda key: key == "plant")
    ('plant=g1', 'seed=')
    """
    out = []
    for item in overrides:
        key, eq, value = item.partition("=")
        plain = eq and key[:1] not in "+~" and "@" not in key and "${" not in value and not is_group(key)
        out.append(f"{key}=" if plain else item)
    return tuple(out)

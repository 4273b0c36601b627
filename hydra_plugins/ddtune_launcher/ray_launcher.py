"""``hydra/launcher=ray`` and ``ray_cluster``: Hydra's Ray launcher, awaiting every job of a sweep
(see :mod:`pipeline.tracking.launchers`). Without the ``ray`` extra installed this module defines nothing."""

from __future__ import annotations

from collections.abc import Sequence

try:
    from hydra_plugins.hydra_ray_launcher.ray_launcher import RayLauncher as _PluginRayLauncher
except ImportError:  # pragma: no cover - pip install -e ".[ray]"
    _PluginRayLauncher = None

if _PluginRayLauncher is not None:
    from hydra.core.utils import JobReturn

    class RayLauncher(_PluginRayLauncher):
        """Every job submitted at once and every one awaited; a job whose worker was lost fails alone."""

        def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
            from pipeline.tracking.launchers import launch_all

            return launch_all(self, job_overrides, initial_job_idx)

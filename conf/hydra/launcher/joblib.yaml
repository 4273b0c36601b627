# Hydra's joblib launcher (hydra-joblib-launcher), its jobs dispatched to the workers in batches
# (batch_size: auto becomes a quarter of a worker's share, at most 8): `hydra/launcher=joblib`.
_target_: hydra_plugins.ddtune_launcher.joblib_launcher.JoblibLauncher
n_jobs: -1
batch_size: auto

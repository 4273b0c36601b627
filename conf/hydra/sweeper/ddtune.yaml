# The pipeline's sweeper: Hydra's basic sweeper, checking a batch before it launches by one
# composition per shape of job (same group choices, same keys) instead of one per job.
_target_: hydra_plugins.ddtune_launcher.sweeper.ShapeCheckedSweeper
max_batch_size: null
params: null

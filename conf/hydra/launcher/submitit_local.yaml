# Submitit's local executor: every job in its own process on this machine, as SLURM would run it
# (a check of a SLURM set-up without a cluster). It starts the jobs of a batch at once: bound them
# with hydra.sweeper.max_batch_size (e.g. 2 on 2 cores).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1
tasks_per_node: 1
nodes: 1
name: ${hydra.job.name}

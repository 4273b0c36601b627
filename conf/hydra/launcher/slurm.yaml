# SLURM through submitit: `hydra/launcher=slurm hydra.launcher.partition=<partition>`. One array job
# per sweep (batch), at most array_parallelism tasks at once. sbatch exports the launching shell's
# environment, so MLFLOW_TRACKING_URI and the sweep's parent run reach every task; the nodes need the
# project installed (`setup` runs before each task, e.g. ["source ~/venvs/ddtune/bin/activate"]) and
# a shared file system for the sweep folder (submitit's pickles live in it).
defaults:
  - submitit_slurm
  - _self_

partition: null
account: null
qos: null
timeout_min: 30           # per job
cpus_per_task: 1
mem_gb: 2
array_parallelism: 256
max_num_timeout: 0
setup: null

# A private Ray on this machine, started for the sweep and stopped after it: `hydra/launcher=ray`.
# hydra.launcher.ray.init.num_cpus bounds the parallel jobs (null: every core).
_target_: hydra_plugins.ddtune_launcher.ray_launcher.RayLauncher   # the plugin's, awaiting every job (a lost worker fails its job alone)
ray:
  init:
    address: null
    num_cpus: null
    include_dashboard: false
    log_to_driver: true
    runtime_env:
      env_vars: ${ddtune.forwarded_env:}
  remote:
    num_cpus: 1
    max_retries: 0

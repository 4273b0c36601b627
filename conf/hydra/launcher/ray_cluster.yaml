# Join a running Ray cluster: `hydra/launcher=ray_cluster` with RAY_ADDRESS exported (for example
# 127.0.0.1:6379 or head-node:6379). The jobs log to the tracking server in MLFLOW_TRACKING_URI
# (start one with `ddtune-server`); the launching process forwards the tracking URI, the
# sweep's parent run and MLflow's retry settings to every worker (runtime_env.env_vars).
_target_: hydra_plugins.ddtune_launcher.ray_launcher.RayLauncher   # the plugin's, awaiting every job (a lost worker fails its job alone)
ray:
  init:
    address: ${oc.env:RAY_ADDRESS,auto}
    # This machine's address in the cluster; Ray guesses a non-loopback one, so a cluster on
    # 127.0.0.1 needs RAY_NODE_IP_ADDRESS=127.0.0.1.
    _node_ip_address: ${oc.env:RAY_NODE_IP_ADDRESS,null}
    # The launcher sets object_store_memory unless a value is given, and joining a running cluster
    # with it fails ("must not be provided"): null leaves the cluster's own.
    object_store_memory: null
    log_to_driver: true
    runtime_env:
      env_vars: ${ddtune.forwarded_env:}
      # On a cluster whose nodes do not have the project installed, ship it with the jobs:
      # working_dir: ${hydra:runtime.cwd}   (and pip: [...] for its dependencies)
  remote:
    num_cpus: 1           # one job per core
    max_retries: 0        # a job whose worker died is reported failed, not run twice

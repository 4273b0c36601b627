# Given to pyswarms through LOG_CFG so that building an optimiser leaves the logging set-up of the
# run (Hydra's job log) as it is: an incremental configuration changes nothing.
version: 1
incremental: true
disable_existing_loggers: false

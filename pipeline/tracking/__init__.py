"""MLflow: the store (:mod:`~pipeline.tracking.store`), a job's run (:mod:`~pipeline.tracking.tracker`,
:mod:`~pipeline.tracking.job`), sweeps (:mod:`~pipeline.tracking.callbacks`, :mod:`~pipeline.tracking.sweep`,
:mod:`~pipeline.tracking.launchers`) and a tracking server for several machines
(:mod:`~pipeline.tracking.server`). What the UI shows of a run is :mod:`pipeline.record.names`."""

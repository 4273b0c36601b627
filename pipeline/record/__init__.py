"""What a run leaves for its user: the files in its output folder (:mod:`~pipeline.record.artifacts`),
its figures (:mod:`~pipeline.record.plots`), the lines it prints (:mod:`~pipeline.record.console`),
and what the MLflow UI shows of it: names, params, metrics, descriptions (:mod:`~pipeline.record.names`)
and the links that open it (:mod:`~pipeline.record.links`)."""

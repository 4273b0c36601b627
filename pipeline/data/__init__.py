"""Data in and out of a run: the data sources of a simulated experiment (:mod:`~pipeline.data.sources`),
recorded experiments (:mod:`~pipeline.data.recorded`) and the one CSV reader and writer
(:mod:`~pipeline.data.files`)."""

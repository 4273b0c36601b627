"""The stages of a run: acquire, prefilter, tune, validate (with the data-based prediction and the
verdict), the simulation loop they share, and their sequence (:mod:`~pipeline.stages.execute`)."""

# With plant=recorded the experiment is read from plant.path; there is no signal to generate.
_target_: pipeline.signals.Recorded

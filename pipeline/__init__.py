"""The experiment pipeline, grouped by role, each group importing only those before it:

* :mod:`pipeline.data`: data sources, recorded experiments, the CSV reader and writer;
* :mod:`pipeline.config`: the composed Hydra config read once into settings and components;
* :mod:`pipeline.stages`: acquire → prefilter → tune → validate, the simulation loop, the verdict;
* :mod:`pipeline.record`: the run's files, figures and console lines;
* :mod:`pipeline.tracking`: MLflow, sweeps, launchers and the tracking server;
* :mod:`pipeline.tools`: reports, benchmarks, studies;

and the orchestrator :mod:`pipeline.job`. ``python -m pipeline [group=option ...]`` runs one job
(``-m`` a sweep).
"""

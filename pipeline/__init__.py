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

import os as _os
import warnings as _warnings

#: The pipeline's linear algebra is on small matrices (a few columns, thousands of rows), where
#: BLAS threads do not pay: beside the other jobs of a sweep, or on a loaded machine, they spin
#: against each other (a 2100 × 8 least-squares solve took 0.25 ms on one thread and 0.8–9.6 ms
#: on two, on a loaded 2-core machine). One thread each, unless the environment says otherwise;
#: set before NumPy is first imported (``python -m pipeline`` and every job of a sweep), and
#: inherited by the workers a launcher starts.
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")
for _name in BLAS_THREADS:
    _os.environ.setdefault(_name, "1")

# conf/hydra/launcher/joblib.yaml, ray.yaml and submitit_local.yaml set the plugins' own configs of
# those names (their keys are checked against the plugins' schemas): Hydra says so in a deprecation
# warning, in the launching process and in every worker that composes a job (they import pipeline).
_warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/\w+' is validated against ConfigStore schema")

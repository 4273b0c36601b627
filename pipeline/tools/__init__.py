"""Commands beside the main one: reports of tracked runs (``ddtune-report``), the paper-layout tables,
the benchmark figures (``ddtune-bench``) and the prediction study (``ddtune-prediction-study``)."""

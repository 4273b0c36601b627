"""What the MLflow UI shows: run names from the choices, short params, comparable metrics,
descriptions and provenance (the browser itself: tests/test_browser.py)."""

from __future__ import annotations

import itertools

import pytest
from mlflow.tracking import MlflowClient

from helpers import store_uri
from pipeline.record import names as ui


def test_table1_job_names_are_unique_and_name_case_and_method():
    cases, methods = [f"case{i}" for i in range(1, 8)], ["vrft", "mvrft", "mvrft_d"]
    names = [ui.run_name({"method": m, "plant": "usm_load", "data": "sinusoid", "case": c}, {"case": c, "method": m})
             for c, m in itertools.product(cases, methods)]
    assert len(set(names)) == 21
    assert names[0] == "vrft · usm_load · case1"
    assert all(c in n and m in n.split(" · ")[0] for n, (c, m) in zip(names, itertools.product(cases, methods)))
    # the default run is not named like a Table-1 job
    assert ui.run_name({"method": "mvrft_d", "plant": "usm_load", "data": "sinusoid"}) == "mvrft_d · usm_load · sinusoid"
    assert ui.sweep_name({"case": cases, "method": methods}, 21, "table1") == "table1: case × method, 21 jobs"


def test_swept_values_are_named_with_their_key():
    swept = {"plant": "g2", "seed": "3", "plant.noise_std": "0.01"}
    assert ui.run_name({"method": "vrft", "plant": "g2"}, swept) == "vrft · g2 · seed 3 · noise_std 0.01"


def test_short_params_leave_out_targets_nones_tracking_and_defaults():
    values = {"method._target_": "methods.vrft.VRFT", "method.filter": "m1m", "plant.noise_std": "0.01",
              "plant.seed": "None", "tracking.root": "/x", "seed": "0"}
    defaults = {**values, "plant.noise_std": "0.0"}
    out = ui.short_params({"method": "vrft", "plant": "g1", "data": "step"}, values, defaults)
    assert out == {"method": "vrft", "plant": "g1", "data": "step", "plant.noise_std": "0.01"}
    typed = ui.short_params({"method": "vrft"}, values, defaults, typed=("seed", "method"))  # (typed, as the default)
    assert typed["seed"] == "0" and typed["method.filter"] == "m1m" and "method._target_" not in typed


def test_rounding_keeps_the_significant_digits():
    assert ui.rounded(0.0119712345678) == 0.0119712
    assert ui.rounded(362.123456789) == 362.123
    assert ui.rounded(-4.0e-9 * 1.23456789) == pytest.approx(-4.93827e-9, rel=1e-12)


def test_a_run_carries_names_params_metrics_description_provenance_and_its_data(run):
    doc, out = run("plant=g1", "method=vrft", "data.duration=20", "plant.noise_std=0.001")
    client = MlflowClient(store_uri(run.store))
    mr = client.get_run(doc["mlflow_run_id"])
    assert mr.info.run_name == "vrft · g1 · step"
    params = mr.data.params
    assert {k: params[k] for k in ("method", "plant", "data", "controller", "optimiser")} == {
        "method": "vrft", "plant": "g1", "data": "step", "controller": "pid", "optimiser": "least_squares"}
    assert params["plant.noise_std"] == "0.001"
    assert not [k for k, v in params.items() if k.endswith("_target_") or v == "None" or k.startswith("tracking.")]
    assert "method.filter" not in params and "controller.form" not in params  # (untyped, as composed: not logged)
    m = mr.data.metrics
    assert m["gain.KP"] == pytest.approx(doc["params"]["KP"], rel=1e-5)
    assert m["J_criterion"] == pytest.approx(doc["metrics"]["J_V"], rel=1e-5)
    import pandas as pd

    val = pd.read_csv(out / "validation.csv")
    assert m["J_track"] == pytest.approx(float(((val.y - val.r) ** 2).sum()), rel=1e-5)  # the tuned loop's Σ(y − r)²
    assert mr.data.tags["criterion"].startswith("J_V")
    assert mr.data.tags["mlflow.note.content"].startswith("improved: J0 ")
    assert mr.data.tags["mlflow.source.name"] == "python -m pipeline" and mr.data.tags["launcher"] == "basic"
    assert "mlflow.user" in mr.data.tags
    (dataset,) = mr.inputs.dataset_inputs
    assert dataset.dataset.name == "step data" and len(dataset.dataset.digest) >= 8
    assert dataset.dataset.source_type == "local" or "experiment.csv" in dataset.dataset.source


def test_vtiger_runs_have_a_tracking_error_and_their_own_criterion(run):
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=30", "optimiser.iters=20", "optimiser.n_particles=10")
    client = MlflowClient(store_uri(run.store))
    mr = client.get_run(doc["mlflow_run_id"])
    assert mr.data.metrics["J_track"] > 0 and "J_criterion" in mr.data.metrics
    assert mr.data.tags["criterion"].startswith("virtual settling time")

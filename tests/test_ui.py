"""What the MLflow UI shows: run names from the choices, short params, comparable metrics,
descriptions and provenance (the browser itself: tests/test_browser.py)."""

from __future__ import annotations

import itertools
import json
import os

import pytest
from mlflow.tracking import MlflowClient

from helpers import store_uri
from pipeline.record import names as ui


def test_table1_job_names_are_unique_and_name_case_and_method():
    cases, methods = [f"case{i}" for i in range(1, 8)], ["vrft", "mvrft", "mvrft_d"]
    names = [ui.run_name({"method": m, "plant": "usm_load", "data": "sinusoid", "case": c}, {"case": c, "method": m})
             for c, m in itertools.product(cases, methods)]
    assert len({n[:20] for n in names}) == 21  # (unique where the runs table cuts them)
    assert names[0] == "case1 · vrft · usm_load"
    assert all(n.split(" · ")[:2] == [c, m] for n, (c, m) in zip(names, itertools.product(cases, methods)))
    # the default run is not named like a Table-1 job
    assert ui.run_name({"method": "mvrft_d", "plant": "usm_load", "data": "sinusoid"}) == "mvrft_d · usm_load · sinusoid"
    assert ui.sweep_name({"case": cases, "method": methods}, 21, "table1") == "table1: case × method, 21 jobs"


def test_swept_values_are_named_with_their_key():
    swept = {"plant": "g2", "seed": "3", "plant.noise_std": "0.01"}
    assert ui.run_name({"method": "vrft", "plant": "g2"}, swept) == "g2 · seed 3 · noise_std 0.01 · vrft"


def test_every_param_of_a_table1_job_filters_without_quoting(run):
    """``params.<name> = '…'`` parses in MLflow's filter syntax for every param a job logs (``case`` is
    a keyword there: the case is logged as ``case_id``), and finds the run."""
    from mlflow.utils.search_utils import SearchUtils

    doc, _ = run("experiment=table1", "plant=usm_load", "case=case2", "method=vrft")
    client = MlflowClient(store_uri(run.store))
    params = client.get_run(doc["mlflow_run_id"]).data.params
    assert params["case_id"] == "case2" and "case" not in params
    for name, value in params.items():
        SearchUtils.parse_search_filter(f"params.{name} = {value!r}")
    exp = client.get_run(doc["mlflow_run_id"]).info.experiment_id
    found = client.search_runs([exp], "params.case_id = 'case2' and params.method = 'vrft'")
    assert doc["mlflow_run_id"] in {r.info.run_id for r in found}


def test_short_params_leave_out_targets_nones_tracking_and_defaults():
    values = {"method._target_": "methods.vrft.VRFT", "method.filter": "m1m", "plant.noise_std": "0.01",
              "plant.seed": "None", "tracking.root": "/x", "seed": "0", "data.seed": "0"}
    raw = {**values, "data.seed": "${seed}"}
    out = ui.short_params({"method": "vrft", "plant": "g1", "data": "step"}, values,
                          ui.changed_keys(raw, ["plant.noise_std", "tracking.root"]))
    assert out == {"method": "vrft", "plant": "g1", "data": "step", "plant.noise_std": "0.01"}
    typed = ui.short_params({"method": "vrft"}, values, ui.changed_keys(raw, ("seed", "method")))
    assert typed["seed"] == "0" and typed["method.filter"] == "m1m" and "method._target_" not in typed
    assert typed["data.seed"] == "0"  # (it follows the typed seed by interpolation)


def test_params_are_the_values_that_differ_from_what_the_choices_compose_to(run):
    """changed_keys against an independent composition of the same choices without the typed values."""
    from helpers import compose
    from pipeline.config.context import config_values, raw_values

    typed = ["plant=dc_motor", "method=vrft", "controller=pid_dc_motor", "seed=3", "data.duration=2",
             "plant.noise_std_rpm=0.5", "data.amplitude=10"]
    cfg, base = compose(typed), compose(["plant=dc_motor", "method=vrft", "controller=pid_dc_motor"])
    values, defaults = config_values(cfg), config_values(base)
    differ = {k for k, v in values.items() if defaults.get(k) != v}
    changed = ui.changed_keys(raw_values(cfg), ["seed", "data.duration", "plant.noise_std_rpm", "data.amplitude"])
    assert differ <= changed and {"plant.seed", "seed"} <= differ
    assert all(values[k] == defaults.get(k) for k in changed - differ)  # (a typed default is shown too)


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
    assert json.loads(dataset.dataset.schema) == {"mlflow_colspec": [
        {"type": "double", "name": c, "required": True} for c in pd.read_csv(out / "experiment.csv").columns]}


def test_the_datasets_schema_is_the_one_mlflow_infers():
    """The run's dataset carries the schema MLflow's own inference gives (types, missing values),
    computed without its value-by-value test."""
    import warnings

    import numpy as np
    import pandas as pd
    from mlflow.types.utils import _infer_schema

    from pipeline.tracking.tracker import frame_schema

    frame = pd.DataFrame({"t": np.arange(5) * 0.1, "run": np.arange(5), "y": [0.0, 1.0, np.nan, 1.0, 1.0],
                          "note": ["a", None, "b", "c", "d"], "ok": [True] * 5})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (MLflow's hint on integer columns)
        assert frame_schema(frame).to_dict() == _infer_schema(frame).to_dict()
        assert [c["required"] for c in frame_schema(frame).to_dict()] == [True, True, False, False, True]
    assert frame_schema(frame.iloc[:0]) is None


def test_vtiger_runs_have_a_tracking_error_and_their_own_criterion(run):
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=30", "optimiser.iters=20", "optimiser.n_particles=10")
    client = MlflowClient(store_uri(run.store))
    mr = client.get_run(doc["mlflow_run_id"])
    assert mr.data.metrics["J_track"] > 0 and "J_criterion" in mr.data.metrics
    assert mr.data.tags["criterion"].startswith("virtual settling time")


def _job(num, overrides, method, j, verdict="improved", j0=100.0, status="ok"):
    from pipeline.tracking.sweep import JobOutcome

    metrics = {} if j is None else {"J": j, "J0": j0, "J_track": 10 * j, "J0_track": 10 * j0}
    return JobOutcome(f"{num}_" + ",".join(sorted(overrides)), overrides,
                      {"status": status, "verdict": verdict, "method": method, "metrics": metrics})


def test_the_winner_of_each_case_is_the_method_with_the_lowest_mean_j_over_seeds():
    from pipeline.tracking.sweep import best_job, rank_metric, verdict_counts, winners

    jobs = [_job(0, ["case=case1", "method=vrft", "seed=0"], "vrft", 3.0),
            _job(1, ["case=case1", "method=vrft", "seed=1"], "vrft", 1.0),  # mean 2.0
            _job(2, ["case=case1", "method=mvrft_d", "seed=0"], "mvrft_d", 1.5),
            _job(3, ["case=case1", "method=mvrft_d", "seed=1"], "mvrft_d", 2.9),  # mean 2.2: the best job is vrft's
            _job(4, ["case=case2", "method=vrft", "seed=0"], "vrft", 0.01, verdict="unstable"),  # never wins
            _job(5, ["case=case2", "method=mvrft_d", "seed=0"], "mvrft_d", 5.0),
            _job(6, ["case=case2", "method=mvrft", "seed=0"], "mvrft", None, status="failed")]
    assert rank_metric(jobs) == "J"
    found = winners(jobs, ["case", "method", "seed"], "J")
    assert [(w.group, w.label) for w in found] == [("case=case1", "vrft"), ("case=case2", "mvrft_d")]
    assert found[0].value == pytest.approx(2.0) and found[0].job.name.startswith("1_")
    assert list(found[0].scores) == ["vrft", "mvrft_d"] and found[0].initial == pytest.approx(100.0)
    assert best_job(jobs, "J").name.startswith("1_")  # (the unstable job's J 0.01 is not a result)
    assert verdict_counts(jobs) == {"improved": 5, "unstable": 1, "failed": 1}


def test_a_sweep_without_a_reference_model_is_ranked_on_the_tracking_error():
    from pipeline.tracking.sweep import rank_metric, winners

    jobs = [_job(0, ["plant=g1"], "vtiger", 2.0), _job(1, ["plant=g2"], "vtiger", 1.0)]
    for job in jobs:
        del job.doc["metrics"]["J"]
    assert rank_metric(jobs) == "J_track"
    found = winners(jobs, ["plant"], "J_track")
    assert [(w.group, w.label, w.value, w.initial) for w in found] == [("plant=g1", "vtiger", 20.0, 1000.0),
                                                                       ("plant=g2", "vtiger", 10.0, 1000.0)]
    assert rank_metric([_job(0, [], "vrft", None, status="failed")]) is None


def test_the_links_open_the_ui_the_user_runs(run, capsys):
    """``tracking.ui_url``: the printed run page and ``mlflow ui`` command use its port; a server's
    own address otherwise; the runs view filtered and sorted lowest first."""
    from pipeline.record.links import runs_url, ui_link

    doc, _ = run("data.duration=10", "tracking.ui_url=http://127.0.0.1:5001")
    out = capsys.readouterr().out
    exp = MlflowClient(store_uri(run.store)).get_run(doc["mlflow_run_id"]).info.experiment_id
    assert f"--port 5001  then  http://127.0.0.1:5001/#/experiments/{exp}/runs/{doc['mlflow_run_id']}" in out
    assert ui_link("http://server:5000", "1", "abc").startswith("http://server:5000/#/experiments/1/runs/abc\n")
    assert runs_url("sqlite:///x.db", "1", "tags.a = 'b'", order_by="J") == (
        "http://127.0.0.1:5000/#/experiments/1/runs?workflowType=machine_learning&searchFilter=tags.a%20%3D%20%27b%27"
        "&orderByKey=metrics.%60J%60&orderByAsc=true")


@pytest.mark.slow
@pytest.mark.cli
def test_mlflow_ui_on_the_embedded_store_serves_every_artifact(tmp_path):
    """The printed ``mlflow ui`` command on the default store: every artifact of a sweep's job, of
    its parent and of a recorded run answers 200 through the UI's endpoint; PNGs decode, JSON parses."""
    import shutil
    import signal
    import subprocess
    import sys

    from helpers import ROOT, artifact_paths, check_artifact, cli, fetch_artifact, free_port, parent_of, wait_for

    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    res = cli("pipeline", "-m", "plant=g1", "method=vrft,frit", "data.duration=20", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    res = cli("pipeline", "plant=recorded", "plant.path=examples/g1_step.csv", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    uri = store_uri(tmp_path / "outputs")
    port = free_port()
    ui = subprocess.Popen([sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--port", str(port)],
                          cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        import urllib.request

        def up() -> bool:
            try:
                return urllib.request.urlopen(url + "/health", timeout=1).status == 200
            except OSError:
                return False

        assert wait_for(up, 120, 0.5), "mlflow ui did not start"
        client = MlflowClient(uri)
        (sweep_dir,) = list(tmp_path.glob("outputs/multirun/*/*"))
        parent = parent_of(uri, sweep_dir)
        runs = client.search_runs([parent.info.experiment_id])
        recorded = [r for r in runs if r.data.tags.get("choice.plant") == "recorded"]
        job = next(r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id)
        assert len(recorded) == 1
        for run in (job, parent, recorded[0]):
            paths = artifact_paths(client, run.info.run_id)
            assert any(p.endswith(".png") for p in paths) and any(p.endswith(".json") for p in paths), paths
            for path in paths:
                check_artifact(path, fetch_artifact(url, run.info.run_id, path))
    finally:
        os.killpg(ui.pid, signal.SIGTERM)
        ui.wait(timeout=30)

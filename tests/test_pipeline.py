"""The real pipeline on small cases: composed configs, summary.json, MLflow runs, sweeps, reports."""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers import cli, compose


def test_a_run_names_its_commit_and_git_is_asked_once_per_process(monkeypatch):
    """The provenance tag is the checkout's commit, from one ``git`` call however many runs follow."""
    import subprocess

    from helpers import ROOT
    from pipeline.record import names

    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    calls = []
    real = subprocess.run
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: calls.append(a) or real(*a, **k))
    names.git_commit.cache_clear()
    tags = [names.provenance_tags(None) for _ in range(3)]
    assert [t.get("mlflow.source.git.commit") for t in tags] == [head.stdout.strip() or None] * 3
    assert len(calls) == 1


def test_main_job_records_summary_and_mlflow(run):
    doc, out = run("plant=g1", "method=vrft", "data.duration=20", "plots=true")
    assert doc["status"] == "ok" and doc["error"] is None
    assert (doc["plant"], doc["method"], doc["data"], doc["optimiser"]) == ("g1", "vrft", "step", "least_squares")
    assert set(doc["params"]) == {"KP", "KI", "KD"}
    assert doc["initial_params"] == pytest.approx({"KP": 0.6, "KI": 0.381971, "KD": 0.23562})
    m = doc["metrics"]
    for key in ("J", "J0", "overshoot_pct", "settling_time_s", "rise_time_s", "gain_margin_db",
                "phase_margin_deg", "tune_time_s", "closed_loop_stable"):
        assert key in m, key
    assert m["J"] < m["J0"]  # VRFT brings the loop closer to M than the ZN controller
    assert m["closed_loop_stable"] == 1.0
    for f in ("summary.json", "experiment.csv", "validation.csv", "controller.json", "experiment.png", "validation.png"):
        assert (out / f).exists(), f
    ctrl = json.loads((out / "controller.json").read_text())
    assert ctrl["params"] == pytest.approx(doc["params"])
    mr = run.mlflow_run(doc["mlflow_run_id"])
    assert mr.info.status == "FINISHED"
    assert mr.data.tags["choice.plant"] == "g1" and mr.data.tags["choice.method"] == "vrft"
    assert mr.data.params["plant"] == "g1" and mr.data.params["method"] == "vrft"
    assert "plant.discretisation" not in mr.data.params  # (as the choices compose it: the .hydra artifact has it)
    assert any(n.startswith("method.reference_model: auto gives M(s) = 1/(") for n in doc["notes"])
    assert mr.data.metrics["J"] == pytest.approx(m["J"], rel=1e-5)
    assert mr.data.metrics["gain.KP"] == pytest.approx(doc["params"]["KP"], rel=1e-5)
    names = {a.path for a in _artifacts(run, doc["mlflow_run_id"])}
    assert {"summary.json", "experiment.csv", "controller.json", "validation.png"} <= names


def _artifacts(run, run_id):
    from mlflow.tracking import MlflowClient

    from helpers import store_uri

    return MlflowClient(store_uri(run.store)).list_artifacts(run_id)


def test_validation_matches_independent_closed_loop(run):
    """J from the pipeline equals Σ(y − M r)² of python-control's state-space closed loop.

    Both are state-space simulations of the same loop, so they agree to rounding.
    """
    import control

    doc, out = run("plant=g2", "data.duration=15", "reference_model@method.reference_model=unit_second_order")
    import pandas as pd

    from methods.core.controllers import pid
    from methods.core.transfer import discretise

    g = discretise(np.array([519.84]), np.polymul(np.polymul([7, 18], [1, 1]), [5, 2]), 0.01)
    c = pid(0.01).tf([doc["params"][k] for k in ("KP", "KI", "KD")])
    loop = control.feedback(control.ss(g.to_control()) * control.ss(c.to_control()), 1)
    t = np.arange(1500) * 0.01
    y = control.forced_response(loop, T=t, U=np.ones_like(t)).outputs
    m = discretise(np.array([1.0]), np.array([1.0, 2.0, 1.0]), 0.01)
    j = float(np.sum((y - m.filter(np.ones_like(t))) ** 2))
    assert doc["metrics"]["J"] == pytest.approx(j, rel=1e-6)
    val = pd.read_csv(out / "validation.csv")
    np.testing.assert_allclose(val["y"], y, atol=1e-8)
    # margins agree with python-control's on the loop
    gm, pm, _, wpc, wgc, _ = control.stability_margins(g.to_control() * c.to_control())
    assert doc["metrics"]["phase_margin_deg"] == pytest.approx(pm, rel=1e-3)
    assert doc["metrics"]["gain_margin_db"] == pytest.approx(20 * np.log10(gm), rel=1e-3)
    assert doc["metrics"]["gain_crossover_rad_s"] == pytest.approx(wgc, rel=1e-3)
    assert doc["metrics"]["phase_crossover_rad_s"] == pytest.approx(wpc, rel=1e-3)


def test_same_seed_same_numbers_and_noise_changes_them(run):
    a, _ = run("plant=g1", "plant.noise_std=0.01", "data.duration=15", "seed=3")
    b, _ = run("plant=g1", "plant.noise_std=0.01", "data.duration=15", "seed=3")
    c, _ = run("plant=g1", "plant.noise_std=0.01", "data.duration=15", "seed=4")
    assert a["params"] == b["params"] and a["metrics"]["J"] == b["metrics"]["J"]
    assert a["params"] != c["params"]


def test_open_loop_prbs_with_instruments(run):
    doc, _ = run("plant=g2", "data=prbs", "data.duration=20", "acquire.loop=open", "plant.noise_std=0.02",
                 "method.instrument=repeat")
    assert doc["status"] == "ok"
    assert "J0" not in doc["metrics"]  # no initial closed loop
    assert doc["metrics"]["closed_loop_stable"] == 1.0


@pytest.mark.parametrize("controller,names", [("pid_velocity", {"KP", "KI", "KD"}), ("pid_filtered", {"KP", "KI", "KD"}),
                                              ("pi", {"KP", "KI"}), ("fir", {"a0", "a1", "a2"})])
def test_controller_groups(run, controller, names):
    args = [f"controller={controller}", "plant=g2", "data.duration=15"]
    if controller == "pi":
        args.append("acquire.initial_params={KP:0.4,KI:0.2}")
    if controller == "pid_velocity":  # eq (22)'s ZN gains in discrete units at ts = 0.01 s
        args += ["acquire.initial_params={KP:0.6,KI:0.00381971,KD:23.562}", "controller.bounds=null"]
    if controller == "fir":
        args += ["acquire.loop=open", "data=prbs"]
    doc, _ = run(*args)
    assert doc["status"] == "ok", doc["error"]
    assert set(doc["params"]) == names


def test_tf_plant_discrete_and_recorded_roundtrip(run, tmp_path):
    """plant=tf with a discrete TF; its experiment.csv read back by plant=recorded gives the same gains."""
    doc, out = run("plant=tf", "plant.num=[0.1]", "plant.den=[1,-0.9]", "plant.ts=0.01", "data=square",
                   "acquire.initial_params={KP:1,KI:1,KD:0}",
                   "data.period=2", "data.duration=6", "method.reference_model.num=[0.2]",
                   "method.reference_model.den=[1,-0.8]", "method.reference_model.ts=0.01")
    assert doc["status"] == "ok", doc["error"]
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}", "method.reference_model.num=[0.2]",
                 "method.reference_model.den=[1,-0.8]", "method.reference_model.ts=0.01")
    assert rec["status"] == "ok", rec["error"]
    assert rec["params"] == pytest.approx(doc["params"], rel=1e-9, abs=1e-12)
    assert rec["metrics"]["J0"] == pytest.approx(doc["metrics"]["J0"], rel=1e-6)
    assert "J" not in rec["metrics"]  # no simulator: no validation run
    assert any("recorded data" in n for n in rec["notes"])


def test_all_paper_plants_compose_and_discretise_exactly():
    """G1–G9 configs: the simulated step response equals the continuous one at the samples (ZOH).

    The plants are simulated in state space (sampled by the matrix exponential), so even the
    five-fold poles of G4–G8 agree to 1e-9; through the discrete polynomials they would not.
    """
    import control
    from hydra.utils import instantiate

    for i in range(1, 10):
        cfg = compose([f"plant=g{i}"])
        plant = instantiate(cfg.plant, _convert_="all")
        sys_c = control.tf(list(cfg.plant.num), list(cfg.plant.den))
        t = np.arange(300) * 0.01
        yc = control.step_response(sys_c, T=t).outputs
        _, yd = plant.simulate_open_loop(np.ones(t.size))
        np.testing.assert_allclose(yd, yc, atol=1e-9 * max(1.0, np.abs(yc).max()), err_msg=f"g{i}")


def test_report_table_from_mlflow(run):
    from helpers import store_uri
    from pipeline.record.console import markdown_table as to_markdown
    from pipeline.tools.report import runs_frame, table

    for p in ("g1", "g2"):
        run(f"plant={p}", "data.duration=10", "tracking.experiment=report_test")
    uri = store_uri(run.store)
    df = runs_frame(uri, "report_test")
    t = table(df, by=["plant", "method"])
    assert list(t["plant"]) == ["g1", "g2"]
    assert {"J", "J0", "gain.KP", "runs"} <= set(t.columns)
    md = to_markdown(t)
    assert md.splitlines()[0] == ("| plant | method | runs | verdicts | J | J0 | overshoot_pct | settling_time_s | "
                                  "gain_margin_db | phase_margin_deg | gain.KP | gain.KI | gain.KD |")
    assert list(t["verdicts"]) == ["improved×1", "improved×1"]
    assert "u_rms" in table(df, by=["plant"], everything=True).columns  # --all
    # a statistic over a group (both runs share the method), against pandas directly
    j = df["metrics.J"].astype(float)
    assert table(df, by=["method"], stat="median")["J"].iloc[0] == pytest.approx(j.median())
    assert table(df, by=["method"], stat="std")["J"].iloc[0] == pytest.approx(j.std())
    assert table(df, by=["method"], stat="max")["runs"].iloc[0] == 2
    with pytest.raises(SystemExit, match="--stat: unknown statistic 'mode'"):
        table(df, stat="mode")


@pytest.mark.cli
@pytest.mark.slow  # (the default suite's sweep on joblib's workers: tests/test_bad_input.py, a job failing)
def test_cli_sweep_joblib_logs_every_job_nested(tmp_path, monkeypatch, capsys):
    """A 3-job sweep on 2 joblib workers: all jobs logged, nested under one parent, report reads them."""
    res = cli("pipeline", "-m", "plant=g1,g2,g3", "method=vrft", "data.duration=10", "hydra/launcher=joblib",
              "hydra.launcher.n_jobs=2", "plant.seed=${hydra:job.num}", "plant.noise_std=0.001", "plots=false",
              cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    summaries = sorted(tmp_path.glob("outputs/multirun/*/*/*/summary.json"))
    assert len(summaries) == 3
    ids = [json.loads(p.read_text())["mlflow_run_id"] for p in summaries]
    assert all(ids)
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{tmp_path / 'outputs' / 'mlflow.db'}")
    runs = [client.get_run(i) for i in ids]
    parents = {r.data.tags.get("mlflow.parentRunId") for r in runs}
    assert len(parents) == 1 and None not in parents
    assert client.get_run(parents.pop()).info.status == "FINISHED"
    assert all(r.info.status == "FINISHED" for r in runs)
    # an interpolation in an override is resolved in each job, not in the launching process
    assert sorted(r.data.params["plant.seed"] for r in runs) == ["0", "1", "2"]
    from pipeline.tools.report import main  # (ddtune-report's code, in this process)

    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["--sweep", "latest", "--by", "plant"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")][2:]
    assert [line.split("|")[1].strip() for line in rows] == ["g1", "g2", "g3"]


def _fir_integrator(common: bool) -> str:
    """The basis z/(zⁱ(z − 1)), i = 0 … 5, written element by element or over its common denominator."""
    if common:
        items = [f"{{num:[1{',0' * (6 - i)}],den:[1,-1,0,0,0,0,0],ts:0.01}}" for i in range(6)]
    else:
        items = [f"{{num:[1,0],den:[1,-1{',0' * i}],ts:0.01}}" for i in range(6)]
    return "controller.basis=[" + ",".join(items) + "]"


def test_basis_controller_over_its_least_common_denominator(run):
    """Elements whose denominators differ only by powers of z share the integrator: C(z, θ) has one
    pole at z = 1, and both ways of writing the basis give the same controller, poles and margins.
    On G = 0.1/(z − 0.9), M = 0.2/(z − 0.8), the ideal controller 2(z − 0.9)/(z − 1) lies in the class."""
    docs = []
    for common in (False, True):
        doc, out = run("plant=tf", "plant.num=[0.1]", "plant.den=[1,-0.9]", "plant.ts=0.01",
                       "method.reference_model={num:[0.2],den:[1,-0.8],ts:0.01}", "method.filter=none",
                       "controller=basis", _fir_integrator(common), "acquire.loop=open", "data=white_noise",
                       "data.duration=10")
        assert doc["status"] == "ok", doc["error"]
        docs.append((doc, json.loads((out / "controller.json").read_text())))
    (a, ca), (b, cb) = docs
    assert ca["transfer_function"] == cb["transfer_function"]
    np.testing.assert_allclose(ca["transfer_function"]["den"][:2], [1.0, -1.0])
    assert ca["transfer_function"]["den"][2:] == [0.0] * (len(ca["transfer_function"]["den"]) - 2)
    np.testing.assert_allclose(list(a["params"].values()), [2.0, -1.8, 0, 0, 0, 0], atol=1e-9)
    for key in ("closed_loop_pole_radius", "phase_margin_deg", "closed_loop_stable"):
        assert a["metrics"][key] == pytest.approx(b["metrics"][key], abs=1e-9), key
    assert a["metrics"]["closed_loop_stable"] == 1.0 and a["metrics"]["closed_loop_pole_radius"] == pytest.approx(0.9)


def test_least_common_denominator_of_shared_factors():
    """(1 − z⁻¹) and (1 − z⁻¹)(1 − 0.5z⁻¹) share a factor: C = θ₀/(1 − z⁻¹) + θ₁/((1 − z⁻¹)(1 − 0.5z⁻¹))
    has the denominator (1 − z⁻¹)(1 − 0.5z⁻¹), and its frequency response is the sum of the elements'."""
    from methods.core.controllers import LinearController
    from methods.core.transfer import DiscreteTF

    ts = 0.1
    parts = (DiscreteTF([1.0], [1.0, -1.0], ts), DiscreteTF([0.3, 0.2], np.convolve([1.0, -1.0], [1.0, -0.5]), ts),
             DiscreteTF([1.0, 0.4], [1.0, -0.5], ts))
    c = LinearController(parts, ("a", "b", "c"))
    np.testing.assert_allclose(c.denominator, np.convolve([1.0, -1.0], [1.0, -0.5]), atol=1e-12)
    theta = np.array([0.7, -1.3, 2.1])
    w = np.linspace(0.1, 30.0, 50)
    np.testing.assert_allclose(c.tf(theta).freqresp(w), sum(t * p.freqresp(w) for t, p in zip(theta, parts)),
                               rtol=1e-10)


def test_recorded_data_states_the_controller_that_took_it(run, tmp_path):
    """The pipeline writes a sidecar with the initial controller beside experiment.csv; a recorded run
    reads it, or plant.initial_params, and otherwise records the controller as unknown (null)."""
    doc, out = run("plant=g1", "data.duration=20", "acquire.initial_params={KP:0.5,KI:0.3,KD:0.2}")
    side = json.loads((out / "experiment.json").read_text())
    assert side["initial_params"] == {"KP": 0.5, "KI": 0.3, "KD": 0.2} and side["controller"] == "pid"
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}")
    assert rec["initial_params"] == {"KP": 0.5, "KI": 0.3, "KD": 0.2}
    stated, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}",
                    "plant.initial_params={KP:0.1,KI:0.1,KD:0.1}")
    assert stated["initial_params"] == {"KP": 0.1, "KI": 0.1, "KD": 0.1}
    (tmp_path / "bare.csv").write_text((out / "experiment.csv").read_text())
    bare, _ = run("plant=recorded", f"plant.path={tmp_path / 'bare.csv'}")
    assert bare["status"] == "ok" and bare["initial_params"] is None
    assert any("controller that took the recorded data is unknown" in n for n in bare["notes"])
    assert bare["params"] == pytest.approx(rec["params"], rel=1e-12)  # VRFT does not need it
    told, _ = run("plant=recorded", f"plant.path={tmp_path / 'bare.csv'}", "acquire.initial_params={KP:1,KI:1,KD:0}")
    assert told["initial_params"] == {"KP": 1.0, "KI": 1.0, "KD": 0.0}
    wrong, _ = run("plant=recorded", f"plant.path={tmp_path / 'bare.csv'}", "plant.initial_params={KP:1,KX:1}",
                   expect_fail=True)
    assert wrong["error"].startswith("plant.initial_params: expected gains")


def test_evaluate_a_given_controller(run):
    """method=none: the given gains go through the same validation; with the initial gains the
    validation run is the initial experiment again (J = J0)."""
    zn, _ = run("plant=g1", "method=none", "data.duration=20")
    assert zn["status"] == "ok", zn["error"]
    assert zn["params"] == zn["initial_params"] and zn["metrics"]["J"] == pytest.approx(zn["metrics"]["J0"], rel=1e-12)
    hand, _ = run("plant=g1", "method=none", "method.params={KP:0.3,KI:0.2,KD:0.1}", "data.duration=20")
    assert hand["params"] == {"KP": 0.3, "KI": 0.2, "KD": 0.1} and hand["metrics"]["J"] != zn["metrics"]["J"]
    assert "optimiser" not in compose(["method=none"])


def test_fixed_parameters_are_held(run):
    """lb = ub fixes a parameter: V-Tiger tunes a PI inside the PID class (KD = 0), no error."""
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=60", "optimiser.iters=10",
                 "method.bounds={lb:[0,0,0],ub:[1.2,0.76,0]}")
    assert doc["status"] == "ok", doc["error"]
    assert doc["params"]["KD"] == 0.0 and doc["params"]["KP"] > 0


def test_replay_a_logged_signal_into_a_simulated_plant(run):
    """data=file replays a CSV column: G2 driven by G1's logged step reference is the G2 step run."""
    ref, out = run("plant=g1", "data.duration=20")
    step, _ = run("plant=g2", "data.duration=20")
    replay, _ = run("plant=g2", "data=file", f"data.path={out / 'experiment.csv'}")
    assert replay["status"] == "ok", replay["error"]
    assert replay["params"] == pytest.approx(step["params"], rel=1e-12)
    assert replay["metrics"]["J"] == pytest.approx(step["metrics"]["J"], rel=1e-12)
    assert replay["metrics"]["settling_time_s"] == step["metrics"]["settling_time_s"]  # judged as a step


def test_a_diverging_tuned_loop_is_an_error(run, capsys):
    """A non-minimum-phase M inverted non-causally gives a controller that destabilises G1: the run
    fails with the reason, it does not end ok with J ≈ 1e30."""
    doc, _ = run("plant=g1", "method.reference_model={num:[-1,1.5],den:[1,-0.5,0],ts:0.01,inverse:noncausal}",
                 "method.filter=none", expect_fail=True)
    assert doc["error"].startswith("method: the tuned controller makes the loop diverge in the validation run")
    assert "closed-loop pole radius 1.01" in doc["error"]


def test_sweep_latest_refuses_a_sweep_without_runs(tmp_path):
    """--sweep latest reads the newest sweep; one whose jobs logged nothing is an error, never the one before."""
    from mlflow.tracking import MlflowClient

    from pipeline.config.schema import TrackingSettings
    from pipeline.tools.report import runs_frame
    from pipeline.tracking.store import prepare

    uri, exp_id = prepare(TrackingSettings(root=str(tmp_path)), tmp_path)
    client = MlflowClient(uri)
    old = client.create_run(exp_id, tags={"sweep.overrides": "a", "sweep.dir": "/s/old"})
    client.create_run(exp_id, tags={"mlflow.parentRunId": old.info.run_id, "sweep.dir": "/s/old"})
    for r in client.search_runs([exp_id]):
        client.set_terminated(r.info.run_id)
    assert len(runs_frame(uri, sweep="latest")) == 1
    client.create_run(exp_id, tags={"sweep.overrides": "b", "sweep.dir": "/s/new"})
    with pytest.raises(SystemExit, match=r"--sweep latest: the latest sweep \(/s/new\) has no finished runs"):
        runs_frame(uri, sweep="latest")


def test_minimal_artifacts_keep_the_summary_and_the_controller(run):
    """``artifacts=minimal`` (thousand-job studies): no data files and no figures, the same numbers."""
    from mlflow.tracking import MlflowClient

    from helpers import store_uri

    full, out_full = run("plant=g1", "method=vrft", "data.duration=5")
    doc, out = run("plant=g1", "method=vrft", "data.duration=5", "artifacts=minimal", "plots=true")
    assert sorted(p.name for p in out.iterdir() if p.is_file() and p.suffix != ".log") == [
        "controller.json", "summary.json"]
    assert (out_full / "experiment.csv").exists() and doc["params"] == full["params"]
    client = MlflowClient(store_uri(run.store))
    logged = {a.path for a in client.list_artifacts(doc["mlflow_run_id"])}
    assert {"summary.json", "controller.json"} <= logged and "experiment.csv" not in logged


# -- the sweeper: one composition per shape of job before a batch (hydra/sweeper=ddtune) -------------
def test_the_sweeper_checks_one_job_per_shape():
    """A 100-job seed study over two plants is checked by two compositions (one per plant), an
    interpolated value and an added key by their own; every job still runs."""
    from types import SimpleNamespace

    from omegaconf import OmegaConf

    from hydra_plugins.ddtune_launcher.sweeper import ShapeCheckedSweeper, job_shape

    calls = []

    class Loader:
        def get_group_options(self, key):
            return ["g1", "g2"] if key == "plant" else []

        def load_sweep_config(self, master_config, sweep_overrides):
            calls.append(tuple(sweep_overrides))

    sweeper = ShapeCheckedSweeper(max_batch_size=None, params=None)
    sweeper.hydra_context, sweeper.config = SimpleNamespace(config_loader=Loader()), OmegaConf.create({})
    batch = [[f"plant={p}", f"seed={s}"] for p in ("g1", "g2") for s in range(50)]
    sweeper.validate_batch_is_legal([*batch, ["plant=g1", "seed=${oops}"], ["plant=g1", "+x=1"]])
    assert calls == [("plant=g1", "seed=0"), ("plant=g2", "seed=0"), ("plant=g1", "seed=${oops}"),
                     ("plant=g1", "+x=1")]
    assert job_shape(["reference_model@method.reference_model=auto", "seed=1"], lambda k: False) == (
        "reference_model@method.reference_model=auto", "seed=")


def test_the_sweepers_check_still_refuses_a_misspelt_key_before_any_job():
    """With the real config loader: a shape whose key does not exist fails the check, as Hydra's own."""
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import ConfigCompositionException

    from pipeline.config.context import config_dir

    with initialize_config_dir(version_base="1.3", config_dir=str(config_dir())):
        master = compose(["plant=g1", "method=vrft"], return_hydra_config=True)
        # (imported after Hydra's plugin scan, which reloads its basic sweeper's module)
        from hydra_plugins.ddtune_launcher.sweeper import ShapeCheckedSweeper

        assert master.hydra.sweeper._target_.endswith("ShapeCheckedSweeper")  # (the default sweeper)
        sweeper = ShapeCheckedSweeper(max_batch_size=None, params=None)
        from types import SimpleNamespace

        sweeper.hydra_context = SimpleNamespace(config_loader=GlobalHydra.instance().config_loader())
        sweeper.config = master
        sweeper.validate_batch_is_legal([["plant=g1", f"seed={s}"] for s in range(3)])
        with pytest.raises(ConfigCompositionException, match="nosie_std"):
            sweeper.validate_batch_is_legal([["plant=g1", "seed=0"], ["plant=g1", "plant.nosie_std=0.1"]])


def test_joblib_sweeps_dispatch_their_jobs_in_batches(monkeypatch):
    """hydra/launcher=joblib is the pipeline's launcher; batch_size: auto becomes a quarter of a
    worker's share (1 to 8), a batch size given in the config is kept."""
    from hydra_plugins.ddtune_launcher import joblib_launcher
    from hydra_plugins.ddtune_launcher.joblib_launcher import MAX_BATCH, JoblibLauncher, batch_size

    cfg = compose(["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_ == "hydra_plugins.ddtune_launcher.joblib_launcher.JoblibLauncher"
    assert cfg.hydra.launcher.batch_size == "auto" and cfg.hydra.launcher.n_jobs == 2
    assert [batch_size(n, 2) for n in (1, 8, 16, 40, 200, 10_000)] == [1, 1, 2, 5, MAX_BATCH, MAX_BATCH]
    assert batch_size(100, -1) >= 1
    launched = {}
    monkeypatch.setattr(joblib_launcher._PluginJoblibLauncher, "launch",
                        lambda self, jobs, idx: launched.update(self.joblib) or [])
    JoblibLauncher(n_jobs=2, batch_size="auto").launch([["seed=1"]] * 40, 0)
    assert launched["batch_size"] == 5
    JoblibLauncher(n_jobs=2, batch_size=3).launch([["seed=1"]] * 40, 0)
    assert launched["batch_size"] == 3


def test_report_finds_the_latest_sweep_of_its_kind_a_sweep_by_its_folder_and_refuses_an_empty_one(tmp_path, capsys):
    """``table1 --sweep latest`` is the latest Table-1 sweep although another sweep ran since;
    ``--sweep <folder>`` finds the jobs of the sweep in that folder; a report with no runs exits 1."""
    from mlflow.tracking import MlflowClient

    from pipeline.config.schema import TrackingSettings
    from pipeline.tools.report import main, runs_frame
    from pipeline.tracking.store import prepare

    uri, exp_id = prepare(TrackingSettings(root=str(tmp_path)), tmp_path)
    client = MlflowClient(uri)
    folders = {name: tmp_path / "multirun" / name for name in ("table1", "other")}
    for name, folder in folders.items():  # the Table-1 sweep first, another after it
        folder.mkdir(parents=True)
        parent = client.create_run(exp_id, tags={"sweep.overrides": name, "sweep.dir": str(folder)})
        choices = {"choice.case": "case1", "choice.method": "vrft"} if name == "table1" else {"choice.method": "vrft"}
        job = client.create_run(exp_id, tags={"mlflow.parentRunId": parent.info.run_id, "sweep.dir": str(folder),
                                              **choices})
        client.log_metric(job.info.run_id, "J", 1.0 if name == "table1" else 2.0)
        for run_id in (parent.info.run_id, job.info.run_id):
            client.set_terminated(run_id)
    assert runs_frame(uri, sweep="latest")["tags.sweep.dir"].tolist() == [str(folders["other"])]
    assert runs_frame(uri, sweep="latest", kind="table1")["tags.sweep.dir"].tolist() == [str(folders["table1"])]
    assert runs_frame(uri, sweep=str(folders["table1"]))["metrics.J"].tolist() == [1.0]
    with pytest.raises(SystemExit, match="no sweep in the store has vtiger jobs"):
        runs_frame(uri, sweep="latest", kind="vtiger")
    capsys.readouterr()
    assert main(["--uri", uri, "--sweep", str(folders["table1"]), "--metrics", "J"]) == 0
    assert capsys.readouterr().out.splitlines()[:3] == ["| runs | verdicts | J |", "|---|---|---|", "| 1 | -×1 | 1 |"]
    with pytest.raises(SystemExit, match="error: --metrics: no metric J_nope in the runs"):
        main(["--uri", uri, "--metrics", "J_nope"])
    empty = tmp_path / "multirun" / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit, match=f"error: no finished runs in the sweep {empty} to report"):
        main(["--uri", uri, "--sweep", str(empty)])


def test_the_hand_written_loop_of_the_launchers_benchmark_does_each_job(store, tmp_path):
    """``ddtune-bench --only launchers`` sets a sweep's CPU per job against this loop: each of its
    jobs is the experiment, VRFT, the validation, the files and one MLflow run, as a job's."""
    import shutil

    from mlflow.tracking import MlflowClient

    from pipeline.tools.handwritten import loop

    shutil.copy(store / "mlflow.db", tmp_path / "mlflow.db")  # (a store with its schema: no migrations)
    loop(str(tmp_path), 2)
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("handwritten-loop").experiment_id])
    assert len(runs) == 2 and all(r.info.status == "FINISHED" for r in runs)
    for r, folder in zip(sorted(runs, key=lambda r: r.info.start_time), ("job0", "job1"), strict=True):
        assert r.data.metrics["J"] < 0.1 * r.data.metrics["J0"] and 0 < r.data.metrics["KP"] < 0.6
        assert sorted(a.path for a in client.list_artifacts(r.info.run_id)) == [
            "experiment.csv", "summary.json", "validation.csv"]
        assert len((tmp_path / folder / "experiment.csv").read_text().splitlines()) == 501  # (5 s at 10 ms)

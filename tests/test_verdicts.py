"""A completed run says whether its result is any good (pipeline.stages.verdict)."""

from __future__ import annotations


def test_an_unstable_tuned_loop(run):
    doc, _ = run("plant=g4", "data.duration=60")
    assert doc["status"] == "ok" and doc["verdict"] == "unstable"
    assert doc["reasons"][0].startswith("the tuned loop is unstable (closed-loop pole radius 1.0001")


def test_a_plant_that_never_left_its_dead_zone(run):
    """A PI with the default gains on the USM: the motor never moves; within a box where every
    candidate dead zone exceeds the whole input record, CMA-ES stays at its start, cost 0."""
    doc, _ = run("plant=usm_load", "method=mvrft_d", "controller=pi", "controller.bounds={lb:[0,0],ub:[1,1]}",
                 "method.a0=85", "method.a_bounds=[80,90]")  # (a dead zone above every u0: a flat cost)
    assert doc["status"] == "ok" and doc["verdict"] == "suspect"
    assert doc["params"] == {"KP": 0.45, "KI": 0.2, "a": 85.0}
    text = " ".join(doc["reasons"])
    assert "the output hardly moves in the initial experiment" in text and "never have left its dead zone" in text


def test_an_optimiser_that_never_left_its_start_point_is_suspect():
    """A search whose every iteration kept the first cost and whose answer is θ0."""
    from types import SimpleNamespace

    import numpy as np

    from pipeline.stages.verdict import _search

    found = {"suspect": []}
    stuck = SimpleNamespace(history=[2.0, 2.0, 2.0, 2.0], controller_theta=np.array([0.45, 0.2]))
    _search(found, stuck, np.array([0.45, 0.2]))
    assert found["suspect"] == ["the optimiser never left its start point (best cost 2 from the first iteration): "
                                "the data may not constrain the parameters"]
    moved = SimpleNamespace(history=[2.0, 1.0, 1.0], controller_theta=np.array([0.5, 0.2]))
    _search(found, moved, np.array([0.45, 0.2]))
    assert len(found["suspect"]) == 1


def test_a_saturated_actuator(run):
    doc, _ = run("plant=usm_load", "experiment=table1", "case=case1", "method=mvrft")
    assert doc["verdict"] == "suspect"
    assert any(r.startswith("the actuator saturated 8") for r in doc["reasons"])


def test_a_prediction_that_misses_the_loop(run):
    doc, _ = run("experiment=vtiger_fig5", "plant=g1", "method=vtiger", "method.length_s=3", "optimiser.iters=5")
    assert doc["verdict"] == "suspect"
    assert any("the method's prediction misses the validated loop" in r for r in doc["reasons"])


def test_no_better_than_the_initial_controller(run):
    doc, _ = run("plant=g1", "method=none", "data.duration=20")
    assert doc["verdict"] == "no_better" and doc["reasons"][0].startswith("J = ")


def test_recorded_data_that_no_prediction_checks(run, tmp_path):
    sim, out = run("plant=g1", "data=square", "data.duration=40", "data.period=20")
    assert sim["verdict"] == "improved", sim["reasons"]
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}",
                 "reference_model@method.reference_model=unit_second_order", "validate.predictor=none")
    assert rec["verdict"] == "suspect" and "no data-based prediction" in rec["reasons"][0]


def test_fail_on_and_strict_exit_1(run, capsys):
    doc, _ = run("plant=g1", "method=none", "data.duration=20", "strict=true", expect_fail=True)
    assert doc["status"] == "ok" and doc["verdict"] == "no_better"
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: verdict no_better is in fail_on")
    doc, _ = run("plant=g1", "method=none", "data.duration=20", "fail_on=[unstable]")  # not a failure here
    bad, _ = run("plant=g1", "fail_on=[sideways]", "data.duration=5", expect_fail=True)
    assert bad["error"] == "fail_on: unknown verdict(s) ['sideways']; choose from improved, no_better, suspect, unstable"


def test_an_unstable_loop_has_no_margins_and_reports_leave_it_out_of_means(run):
    doc, _ = run("plant=g4", "data.duration=60")
    m = doc["metrics"]
    assert doc["verdict"] == "unstable" and m["closed_loop_stable"] == 0.0
    assert not {"gain_margin_db", "phase_margin_deg"} & set(m), m.keys()
    assert any("it has no margins" in n for n in doc["notes"])


def test_hardly_moves_speaks_of_a_dead_zone_only_where_there_is_one(run):
    """An open-loop record compares nothing (r is the input, y another unit); a closed loop that barely
    responds is suspect without being blamed on a dead zone the plant does not have."""
    doc, _ = run("plant=tf", "plant.num=[0.01]", "plant.den=[1, 1]", "acquire.loop=open", "data=prbs",
                 "data.duration=20")
    assert not any("hardly moves" in r for r in doc["reasons"]), doc["reasons"]
    assert doc["initial_params"] is None  # (no controller took open-loop data: there is no initial loop)
    slow, _ = run("plant=tf", "plant.num=[1]", "plant.den=[1e6, 1]", "data.duration=20",
                  "reference_model@method.reference_model=unit_second_order")
    said = [r for r in slow["reasons"] if "hardly moves" in r]
    assert slow["verdict"] == "suspect" and said and "dead zone" not in said[0], slow["reasons"]
    usm, _ = run("plant=usm_load", "method=mvrft_d", "controller=pi", "controller.bounds={lb:[0,0],ub:[400,4]}")
    assert any("never have left its dead zone" in r for r in usm["reasons"])


def test_a_loop_that_follows_a_slow_reference_model_through_white_noise_moves_as_asked(run):
    """The VRFT instrument study's job (open-loop white noise on G1, M = 1/(s + 1)²): the validation
    run's output moves far less than its white-noise reference, as much as M r does; it is not
    "hardly moving", and the verdict is improved."""
    doc, _ = run("plant=g1", "controller=pi", "data=white_noise", "acquire.loop=open", "data.seed=7",
                 "plant.noise_std=0.02", "reference_model@method.reference_model=unit_second_order", "seed=0")
    assert doc["verdict"] == "improved", doc["reasons"]


def test_a_virtual_response_may_miss_by_the_noise_it_carries():
    """V-Tiger's virtual response carries the data's noise: a miss of 0.23 on a step of 10 with
    noise 0.05 is within the 2 % band plus four times the noise; without noise it is suspect."""
    import numpy as np

    from methods.core.experiment import Experiment
    from pipeline.stages.loop import LoopData
    from pipeline.stages.verdict import judge

    t = np.arange(600) * 0.01
    r = np.where(t >= 1.0, 10.0, 0.0)
    y = r + 0.05 * np.random.default_rng(0).standard_normal(t.size)
    metrics = {"J": 1.0, "J0": 2.0, "virtual_error_max": 0.23}
    loop = LoopData(r=r, u=r, y=r, y_true=r)
    for noisy, expected in ((y, "improved"), (r, "suspect")):
        data = Experiment(ts=0.01, t=t, r=r, u=r, y=noisy, meta={"loop": "closed"})
        verdict = judge(metrics, None, loop, data, None, None, "vtiger", linear=False)
        assert verdict.verdict == expected, verdict
    assert verdict.reasons[0].startswith("the method's prediction misses the validated loop by 0.23")


def test_a_negligible_j0_reports_no_j(run):
    """A plant so slow that neither the loop nor M r moves: J0 ≈ 0, and J says nothing."""
    doc, _ = run("plant=tf", "plant.num=[1]", "plant.den=[1e6, 1]", "data.duration=20")
    m = doc["metrics"]
    assert "J" not in m and "J0" not in m and not any(k.startswith("predicted_J") for k in m)
    assert any(n.startswith("J0 = ") and "negligible" in n for n in doc["notes"])
    assert doc["verdict"] != "improved"


def test_recorded_data_is_improved_only_when_the_band_of_j_lies_below_j0(run):
    sim, out = run("plant=g1", "data=square", "data.duration=40", "data.period=20", "plant.noise_std=0.002")
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}",
                 "reference_model@method.reference_model=unit_second_order")
    m = rec["metrics"]
    assert rec["verdict"] == "improved" and m["predicted_J_hi"] < m["predicted_J0"]
    assert rec["reasons"][0].startswith("predicted overshoot"), rec["reasons"]
    # the same prediction with its band reaching J0 is no evidence
    from pipeline.stages.verdict import judge

    straddles = {**m, "predicted_J_hi": 1.5 * m["predicted_J0"]}
    v = judge(straddles, None, None, None, None, None, "vrft")
    assert v.verdict == "suspect" and "cannot tell the tuned loop from the initial one" in v.reasons[0]
    worse = {**m, "predicted_J": 1.1 * m["predicted_J0"], "predicted_J_hi": 1.2 * m["predicted_J0"]}
    assert judge(worse, None, None, None, None, None, "vrft").verdict == "no_better"


def test_a_step_prediction_keeps_vtigers_steady_state_checks_as_notes(run, caplog):
    """VRFT on a step record that has not settled at its end: the A6 check belongs to V-Tiger, so a
    VRFT run says it only as a note of the prediction (whose virtual response it leaves out: on
    such data it is not exact), never as a warning."""
    doc, _ = run("plant=g1", "data.duration=4")
    assert doc["status"] == "ok"
    assert not [r for r in caplog.records if r.levelname == "WARNING" and "assumption A6" in r.getMessage()]
    assert any(n.startswith("virtual: left out") and "assumption A6" in n for n in doc["notes"]), doc["notes"]


def test_reference_model_auto_scales_to_a_periodic_record_with_dead_time(run):
    """A square-wave record of a plant with 1.5 s of dead time whose initial loop settles within the
    half period: auto takes M from its mean response to the reference's edge, and says so."""
    sim, out = run("plant=tf", "plant.num=[1]", "plant.den=[2, 1]", "plant.delay_s=1.5", "plant.sample_time=0.05",
                   "plant.noise_std=0.005", "data=square", "data.period=60", "data.duration=180", "controller=pi",
                   "acquire.initial_params={KP: 0.67, KI: 0.22}")
    assert sim["status"] == "ok", sim["error"]
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}", "controller=pi")
    assert rec["status"] == "ok", rec["error"]
    said = [n for n in rec["notes"] if n.startswith("method.reference_model: auto gives M(s) = 1/(")]
    assert said and "mean response to the reference's largest edge" in said[0], rec["notes"]


def test_a_plant_far_slower_than_the_experiment_is_never_improved(run):
    """G = 1/(10⁶ s + 1) over 30 s: the output barely moves (J0 ≈ 3e-8), so J proves nothing and no
    settling time exists to compare; the run says suspect, not improved."""
    doc, _ = run("plant=tf", "plant.num=[1]", "plant.den=[1e6,1]")
    assert doc["status"] == "ok" and doc["verdict"] == "suspect", doc["verdict"]
    assert any("no settling times to compare" in r for r in doc["reasons"]), doc["reasons"]

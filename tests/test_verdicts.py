"""A completed run says whether its result is any good (pipeline.stages.verdict)."""

from __future__ import annotations


def test_an_unstable_tuned_loop(run):
    doc, _ = run("plant=g4", "data.duration=60")
    assert doc["status"] == "ok" and doc["verdict"] == "unstable"
    assert doc["reasons"][0].startswith("the tuned loop is unstable (closed-loop pole radius 1.0001")


def test_a_plant_that_never_left_its_dead_zone(run):
    """A PI with the default gains on the USM: the motor never moves, CMA-ES stays at cost 0."""
    doc, _ = run("plant=usm_load", "method=mvrft_d", "controller=pi")
    assert doc["status"] == "ok" and doc["verdict"] == "suspect"
    text = " ".join(doc["reasons"])
    assert "the output hardly moves in the initial experiment" in text
    assert "the optimiser never left its start point" in text
    assert "is not below the initial controller's J0" in text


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

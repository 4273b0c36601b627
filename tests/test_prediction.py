"""Predict before you deploy: the data-based prediction of a tuned loop, its bands, what it cannot
know, its comparison with the simulator's truth, and the input delay that delayed plants need."""

from __future__ import annotations

import numpy as np
import pytest

from methods.core.analysis import loop_margins
from methods.core.controllers import pid
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
from methods.core.results import LoopController, TuningResult
from methods.core.step import step_segment
from methods.core.transfer import DiscreteTF
from methods.predict import choose_predictor, predict_loop
from methods.predict.common import model_figures
from methods.predict.parametric import fit_oe
from methods.predict.periodic import period_of
from pipeline.stages.loop import closed_loop
from plants.linear import LinearPlant

TS = 0.01
G1 = ([64.0], [1.0, 8.0, 24.0, 32.0, 16.0])


def result_for(theta, terms="PI"):
    ctl = pid(TS, terms=terms)
    theta = np.asarray(theta, dtype=float)
    return TuningResult(method="given", controller=ctl, theta=theta, names=ctl.names, loop=LoopController(ctl.tf(theta)),
                        cost=0.0, history=np.zeros(1), n_evals=0)


def square_experiment(plant, theta0, period=20.0, duration=40.0, seed=0):
    n = int(round(duration / TS))
    t = np.arange(n) * TS
    r = np.where(np.floor(t / (period / 2) + 1e-9) % 2 == 0, 1.0, -1.0)
    d = closed_loop(plant, pid(TS, terms="PI").tf(np.asarray(theta0)), r, seed)
    return Experiment(ts=TS, t=t, r=r, u=d.u, y=d.y, meta={"loop": "closed"})


# -- the input delay ---------------------------------------------------------------------------------
def test_delay_shifts_the_response_by_whole_samples():
    u = np.r_[np.zeros(5), np.ones(300)]
    plain = LinearPlant(*G1, sample_time=TS).simulate_open_loop(u)[1]
    late = LinearPlant(*G1, sample_time=TS, delay_s=0.2).simulate_open_loop(u)[1]
    np.testing.assert_allclose(late[20:], plain[:-20], atol=1e-12)
    np.testing.assert_array_equal(late[:25], 0.0)
    g = LinearPlant(*G1, sample_time=TS, delay_s=0.2).linear_model()
    assert g.b[:20].tolist() == [0.0] * 20  # the model carries the delay too (margins, truth)


def test_delay_that_is_not_whole_samples_is_refused():
    with pytest.raises(ConfigError, match="delay_s: 0.005 s is not a whole number of samples"):
        LinearPlant(*G1, sample_time=TS, delay_s=0.005)


# -- which predictor, and which step ---------------------------------------------------------------
def test_step_segment_takes_the_first_step_that_settles():
    t = np.arange(3000) * TS
    r = np.where(t < 10, 0.0, np.where(t < 20, 1.0, 0.0))
    y = np.clip((t - 10) / 2, 0, 1) * (t < 20) + np.clip(1 - (t - 20) / 2, 0, 1) * (t >= 20)
    lo, hi, note = step_segment(r, y, TS)
    assert (lo, hi) == (0, 2000)  # the rest before the step at 10 s, up to r's next change
    assert "t = 10 s" in note and "r has 2 steps" in note
    # the first step is cut short before y settles, so the second starts from no rest: the third is used
    r2 = ((t >= 5) & (t < 10) | (t >= 20)).astype(float)
    y2 = np.interp(t, [0, 5, 10, 11, 13, 20, 22, 30], [0, 0, 0.9, 0.9, 0, 0, 1, 1])
    lo, hi, note = step_segment(r2, y2, TS)
    assert (lo, hi) == (1500, 3000) and "t = 20 s" in note, (lo, hi, note)


def test_the_reference_chooses_the_predictor():
    plant = LinearPlant(*G1, sample_time=TS)
    assert choose_predictor(square_experiment(plant, [0.3, 0.1])) == "periodic"
    assert period_of(np.tile(np.r_[np.ones(10), -np.ones(10)], 6)) == 20
    n = 2000
    step = closed_loop(plant, pid(TS, terms="PI").tf(np.array([0.3, 0.1])), np.ones(n))
    exp = Experiment(ts=TS, t=np.arange(n) * TS, r=np.ones(n), u=step.u, y=step.y, meta={"loop": "closed"})
    assert choose_predictor(exp) == "virtual"
    prbs = np.repeat(np.random.default_rng(0).choice([-1.0, 1.0], 80), 50)
    assert choose_predictor(Experiment(ts=TS, t=np.arange(prbs.size) * TS, r=prbs, u=prbs, y=prbs)) == "parametric"


def test_unknown_predictor_names_its_key():
    plant = LinearPlant(*G1, sample_time=TS)
    with pytest.raises(ConfigError, match="validate.predictor: must be one of auto, .*, got 'oracle'"):
        predict_loop(square_experiment(plant, [0.3, 0.1]), result_for([0.3, 0.1]), "oracle")


# -- the predictors against an independent truth --------------------------------------------------
def test_model_figures_margins_equal_python_control():
    g = LinearPlant(*G1, sample_time=TS, delay_s=0.2).linear_model()
    k = pid(TS, terms="PI").tf(np.array([0.14, 0.11]))
    figs, y, _ = model_figures(g, k, 4000)
    ref = loop_margins(g, k)  # python-control's stability_margins
    assert figs["gain_margin_db"] == pytest.approx(ref["gain_margin_db"], abs=0.01)
    assert figs["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"], abs=0.05)
    assert figs["closed_loop_stable"] == 1.0 and y[-1] == pytest.approx(1.0, abs=1e-4)


def test_periodic_prediction_of_noise_free_data_is_the_true_loop():
    """Closed loop, square wave, no noise: the periodic virtual response of another PI is exact
    (up to what the previous edge leaves), its margins those of the true loop."""
    plant = LinearPlant(*G1, sample_time=TS, delay_s=0.2)
    data = square_experiment(plant, [0.14, 0.11])
    tuned = result_for([0.2, 0.12])
    pred = predict_loop(data, tuned, seed=0, theta0=np.array([0.14, 0.11]))
    assert "periodic" in pred.source and pred.stable is True
    truth, _, _ = model_figures(plant.linear_model(), tuned.loop.feedback, 20000)
    # (the loop has not quite settled when the next edge comes: the previous edge's tail remains)
    assert pred.figures["overshoot_pct"] == pytest.approx(truth["overshoot_pct"], abs=1.5)
    assert pred.figures["gain_margin_db"] == pytest.approx(truth["gain_margin_db"], abs=0.1)
    # (|L| crosses 1 between the first and third harmonics: the interpolation's error, in the band)
    assert pred.figures["phase_margin_deg"] == pytest.approx(truth["phase_margin_deg"], abs=5.0)
    for k in ("overshoot_pct", "gain_margin_db", "phase_margin_deg"):
        lo, hi = pred.bands[k]
        assert lo <= truth[k] <= hi, k


def test_a_crossover_below_the_lowest_harmonic_is_unknown_not_a_number():
    """A sluggish PI crosses |L| = 1 below the square wave's first harmonic (0.31 rad/s): the data
    cannot tell its phase margin."""
    plant = LinearPlant(*G1, sample_time=TS, delay_s=0.2)
    pred = predict_loop(square_experiment(plant, [0.3, 0.1]), result_for([0.083, 0.062]), seed=0)
    true_wc = loop_margins(plant.linear_model(), result_for([0.083, 0.062]).loop.feedback)["gain_crossover_rad_s"]
    assert true_wc < 2 * np.pi / 20
    assert "phase_margin_deg" in pred.unknown and "phase_margin_deg" not in pred.figures
    assert "gain_margin_db" in pred.figures


def test_negative_integral_gain_is_predicted_unstable():
    """KI < 0: a slow pole outside the unit circle that no crossover shows."""
    plant = LinearPlant(*G1, sample_time=TS)
    tuned = result_for([0.1, -0.02])
    assert loop_margins(plant.linear_model(), tuned.loop.feedback)["closed_loop_stable"] == 0.0
    pred = predict_loop(square_experiment(plant, [0.3, 0.1]), tuned, seed=0)
    assert pred.stable is False and "overshoot_pct" not in pred.figures
    assert any("wrong sign at low frequency" in n for n in pred.notes)


def test_output_error_fit_recovers_a_known_plant():
    g = DiscreteTF(np.r_[np.zeros(7), 0.05], [1.0, -0.95], TS)  # 0.05 q^-7 / (1 - 0.95 q^-1)
    u = np.repeat(np.random.default_rng(1).choice([-1.0, 1.0], 120), 25)
    y = g.filter(u) + 0.01 * np.random.default_rng(2).standard_normal(u.size)
    model = fit_oe(u, y, TS)
    assert (model.order, model.delay) == (1, 7)
    assert model.b[0] == pytest.approx(0.05, rel=0.02) and model.f[1] == pytest.approx(-0.95, abs=0.003)
    se = np.sqrt(np.diag(model.cov))
    assert abs(model.f[1] + 0.95) < 4 * se[1]  # the covariance is the right size


@pytest.mark.parametrize("predictor", ["parametric", "spectral"])
def test_open_loop_prbs_predicts_the_loop(predictor):
    plant = LinearPlant(*G1, sample_time=TS, delay_s=0.2, noise_std=0.002, seed=3)
    u = np.repeat(np.random.default_rng(4).choice([-1.0, 1.0], 80), 50)
    ua, y = plant.simulate_open_loop(u, seed=5)
    data = Experiment(ts=TS, t=np.arange(u.size) * TS, r=u, u=ua, y=y, meta={"loop": "open"})
    tuned = result_for([0.14, 0.11])
    pred = predict_loop(data, tuned, predictor, seed=0)
    truth = loop_margins(plant.linear_model(), tuned.loop.feedback)
    assert pred.figures["phase_margin_deg"] == pytest.approx(truth["phase_margin_deg"], abs=5.0)
    assert pred.figures["gain_margin_db"] == pytest.approx(truth["gain_margin_db"], abs=1.0)


# -- in the pipeline -------------------------------------------------------------------------------
SQUARE = ["plant.delay_s=0.2", "plant.noise_std=0.002", "data=square", "data.period=20", "data.duration=40",
          "controller=pi", "acquire.initial_params={KP: 0.14, KI: 0.11}"]


def test_every_method_gets_a_prediction_compared_with_the_truth(run):
    doc, out = run(*SQUARE, "method=none", "plots=true")
    m = doc["metrics"]
    for k in ("overshoot_pct", "settling_time_s", "gain_margin_db", "phase_margin_deg"):
        assert f"predicted_{k}" in m and f"predicted_{k}_band" in m, k
        assert f"prediction_error_{k}" in m, k
    assert abs(m["prediction_error_overshoot_pct"]) < 3 and abs(m["prediction_error_phase_margin_deg"]) < 5
    assert m["prediction_covered"] in (0.0, 1.0) and m["predict_time_s"] > 0
    assert any(n.startswith("predicted overshoot") for n in doc["notes"])
    assert (out / "prediction.png").stat().st_size > 10_000


def test_recorded_square_wave_gets_its_verdict_from_the_prediction(run):
    _, out = run(*SQUARE, "method=none")
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}", "controller=pi", "method=none",
                 "plant.initial_params={KP: 0.14, KI: 0.11}")
    assert rec["status"] == "ok", rec["error"]
    assert "predicted_phase_margin_deg" in rec["metrics"] and "prediction_covered" not in rec["metrics"]
    assert any(r.startswith("predicted overshoot") and "±" in r for r in rec["reasons"]), rec["reasons"]


def test_predicted_unstable_is_the_verdict_of_recorded_data(run):
    doc, out = run(*SQUARE, "method=none", "method.params={KP: 0.1, KI: -0.02}")
    assert doc["verdict"] == "unstable"  # (the simulator's poles say so first)
    assert doc["metrics"]["predicted_stable"] == 0.0 and doc["metrics"]["prediction_covered"] == 1.0
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}", "controller=pi", "method=none",
                 "plant.initial_params={KP: 0.14, KI: 0.11}", "method.params={KP: 0.1, KI: -0.02}")
    assert rec["verdict"] == "unstable"
    assert rec["reasons"][0].startswith("predicted unstable from the data"), rec["reasons"]


def test_the_usm_prediction_says_what_it_cannot_know(run):
    doc, _ = run("plant=usm_load", "method=mvrft_d")
    notes = " ".join(doc["notes"])
    assert "the USM has a dead zone" in notes and "does not cover it" in notes
    assert "dead-zone compensator is left out" in notes


def test_predictor_none_turns_it_off(run):
    doc, out = run(*SQUARE, "method=none", "validate.predictor=none")
    assert not any(k.startswith("predict") for k in doc["metrics"] if k != "predict_time_s")
    assert not (out / "prediction.png").exists()


def test_bad_predictor_is_a_config_error(run):
    doc, _ = run("validate.predictor=oracle", expect_fail=True)
    assert doc["error"].startswith("validate.predictor: must be one of auto, virtual, periodic, spectral, parametric, "
                                   "none, got 'oracle'")


@pytest.mark.slow
def test_the_prediction_study_over_ten_seeds():
    """The README's study: G1-G9 + 0.2 s delay, two 40 s experiments, 10 noise seeds."""
    from pipeline.tools.prediction_study import FIGURES, judge, study

    df = study(seeds=range(10), jobs=2)
    assert len(df) == 9 * 2 * 10 * 2
    assert (df["stable"] == df["predicted_stable"].fillna(True)).all()  # every unstable loop predicted so
    j = judge(df)
    for kind in ("closed_square", "open_prbs"):
        pick = (df["kind"] == kind) & (df["controller"] == "initial PI")
        for k in FIGURES:
            status = j.loc[pick, f"{k}_status"]
            judged = status.isin(["right", "wrong"])
            assert (status[judged] == "right").mean() >= 0.9, (kind, k)
            assert j.loc[pick, f"{k}_covered"].dropna().mean() >= 0.85, (kind, k)


def test_vtiger_finds_the_step_in_a_square_wave_record_and_names_a_short_one(run):
    doc, _ = run("method=vtiger", "data=square", "data.period=40", "data.duration=80", "optimiser.iters=10")
    assert doc["status"] == "ok", doc["error"]
    assert any(n.startswith("V-Tiger used the step of r at t = 0 s") for n in doc["notes"]), doc["notes"]
    bad, _ = run("method=vtiger", "data=square", "data.period=4", "data.duration=40", "optimiser.iters=5",
                 expect_fail=True)
    assert "the step segment V-Tiger used is 2 s long, where r changes again" in bad["error"]

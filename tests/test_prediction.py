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


def test_two_steady_periods_still_give_bands_that_hold_the_truth():
    """Three periods of a square wave leave two steady ones, too few for a spread: the band comes
    from noise replicas of one period about their mean, and holds the true margins."""
    plant = LinearPlant(*G1, sample_time=TS, delay_s=0.2, noise_std=0.002)
    data = square_experiment(plant, [0.14, 0.11], period=20.0, duration=60.0, seed=1)
    tuned = result_for([0.2, 0.12])
    pred = predict_loop(data, tuned, "periodic", seed=0, theta0=np.array([0.14, 0.11]))
    truth = loop_margins(plant.linear_model(), tuned.loop.feedback)
    assert any("about the mean of 2" in n for n in pred.notes), pred.notes
    lo, hi = pred.bands["gain_margin_db"]
    assert lo < pred.figures["gain_margin_db"] < hi and lo <= truth["gain_margin_db"] <= hi
    assert abs(pred.figures["gain_margin_db"] - truth["gain_margin_db"]) < 0.3


def test_a_stiff_plant_from_open_loop_prbs_is_modelled_at_its_own_order():
    """The extended study's stiff plant 1/((10 s + 1)(0.1 s + 1)), open-loop PRBS, seed 0: a
    second-order scan reads a delay of a few samples (it stands in for the fast lag), so the orders
    are also tried at shorter delays; the tuned PIDs (one with a negative KD) are predicted stable,
    as they are, with the true GM."""
    from pipeline.tools.prediction_study import run_case

    rows = run_case("extended", "stiff", "open_prbs", 0)
    for row in rows:
        assert row["stable"] and row["predicted_stable"], row["controller"]
        if row["controller"] != "initial PI":  # (its crossover lies where the 1 s bits hardly excite)
            assert abs(row["pred_gain_margin_db"] - row["true_gain_margin_db"]) <= 1.0, row["controller"]


def test_a_crossover_below_the_lowest_harmonic_is_unknown_to_the_periodic_predictor_not_to_auto():
    """A sluggish PI crosses |L| = 1 below the square wave's first harmonic (0.31 rad/s): the periodic
    predictor cannot tell its phase margin; ``auto`` takes it from the output-error model, which
    reads the whole record, and says where each figure comes from."""
    plant = LinearPlant(*G1, sample_time=TS, delay_s=0.2)
    data, tuned = square_experiment(plant, [0.3, 0.1]), result_for([0.083, 0.062])
    truth = loop_margins(plant.linear_model(), tuned.loop.feedback)
    assert truth["gain_crossover_rad_s"] < 2 * np.pi / 20
    periodic = predict_loop(data, tuned, "periodic", seed=0)
    assert "phase_margin_deg" in periodic.unknown and "phase_margin_deg" not in periodic.figures
    assert "gain_margin_db" in periodic.figures
    auto = predict_loop(data, tuned, seed=0)
    assert "phase_margin_deg" not in auto.unknown
    assert auto.figures["phase_margin_deg"] == pytest.approx(truth["phase_margin_deg"], abs=5.0)
    assert any(n.startswith("figures from periodic:") and "parametric: " in n and "phase_margin_deg" in
               n.split("parametric: ")[1] for n in auto.notes), auto.notes


def test_combine_takes_the_narrowest_of_agreeing_bands_and_widens_over_a_disagreement():
    from methods.core.results import Prediction
    from methods.predict import combine

    a = Prediction(figures={"overshoot_pct": 10.0, "phase_margin_deg": 40.0}, bands={
        "overshoot_pct": (8.0, 12.0), "phase_margin_deg": (39.0, 41.0)}, stable=True)
    b = Prediction(figures={"overshoot_pct": 11.0, "phase_margin_deg": 60.0, "gain_margin_db": 6.0}, bands={
        "overshoot_pct": (10.5, 11.5), "phase_margin_deg": (58.0, 62.0), "gain_margin_db": (5.0, 7.0)}, stable=True)
    c = combine({"periodic": a, "parametric": b}, ("periodic", "parametric"))
    assert c.figures["overshoot_pct"] == 11.0 and c.bands["overshoot_pct"] == (10.5, 11.5)  # agree: narrowest
    assert c.figures["phase_margin_deg"] == 40.0 and c.bands["phase_margin_deg"] == (39.0, 62.0)  # disagree
    assert c.figures["gain_margin_db"] == 6.0  # only one gives it
    assert any("disagree" in n and "phase_margin_deg 40 (periodic) vs 60 (parametric)" in n for n in c.notes)
    assert c.stable is True
    # one predictor sees the loop unstable: unstable is reported (the cautious reading), with a note
    u = combine({"periodic": a, "parametric": Prediction(figures={}, stable=False)}, ("periodic", "parametric"))
    assert u.stable is False and any("disagree on stability: periodic stable, parametric unstable" in n
                                     for n in u.notes), u.notes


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


def test_output_error_fit_finds_a_long_delay_and_says_which_it_cannot_tell_apart():
    """A 20-sample delay behind a slow lag, through a closed loop's smooth input: the search over
    delays finds it (the FIR estimate alone reads 101 samples), and the delays that fit within the
    noise are listed."""
    from methods.predict.parametric import delay_uncertainty

    g = DiscreteTF(np.r_[np.zeros(20), 0.02], [1.0, -0.98], TS)
    u = np.repeat(np.random.default_rng(1).choice([-1.0, 1.0], 60), 100)
    u = DiscreteTF([0.1], [1.0, -0.9], TS).filter(u)  # (a smooth input, as a loop's is)
    y = g.filter(u) + 0.005 * np.random.default_rng(2).standard_normal(u.size)
    model = fit_oe(u, y, TS)
    assert model.order == 1 and abs(model.delay - 20) <= 1, (model.order, model.delay)
    assert model.delay not in model.rival_delays and all(abs(d - model.delay) <= 3 for d in model.rival_delays)
    said = delay_uncertainty(model)
    assert said == "" if not model.rival_delays else said.startswith("; delays ")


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
        assert f"predicted_{k}" in m, k
        assert m[f"predicted_{k}_lo"] <= m[f"predicted_{k}"] <= m[f"predicted_{k}_hi"], k
        assert m[f"prediction_covered_{k}"] == float(m[f"predicted_{k}_lo"] <= m[f"predicted_{k}"] -
                                                     m[f"prediction_error_{k}"] <= m[f"predicted_{k}_hi"]), k
        assert f"prediction_error_{k}" in m, k
    assert abs(m["prediction_error_overshoot_pct"]) < 3 and abs(m["prediction_error_phase_margin_deg"]) < 5
    assert m["prediction_covered"] in (0.0, 1.0) and m["predict_time_s"] > 0
    assert any(n.startswith("predicted overshoot") for n in doc["notes"])
    assert (out / "prediction.png").stat().st_size > 10_000


def test_a_loop_with_poles_near_the_unit_circle_is_predicted_stable_as_it_is(run):
    """G1 from closed-loop PRBS, the output-error model alone: the tuned loop on the fitted model has
    its largest pole at 0.994 in z, where counting the roots outside the circle by the argument
    principle on a grid of 256 points says two (the sampled curve seems to wind about 0): the
    prediction must say stable and hold the truth, as the validated loop is."""
    doc, _ = run("plant.noise_std=0.002", "data=prbs", "data.duration=40", "validate.predictor=parametric")
    m = doc["metrics"]
    assert m["predicted_stable"] == 1.0 and m["prediction_covered"] == 1.0 and doc["verdict"] == "improved"
    assert m["predicted_phase_margin_deg"] == pytest.approx(m["phase_margin_deg"], abs=1.0)


def test_recorded_square_wave_gets_its_verdict_from_the_prediction(run):
    _, out = run(*SQUARE, "method=none")
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}", "controller=pi", "method=none",
                 "plant.initial_params={KP: 0.14, KI: 0.11}")
    assert rec["status"] == "ok", rec["error"]
    assert "predicted_phase_margin_deg" in rec["metrics"] and "prediction_covered" not in rec["metrics"]
    m = rec["metrics"]
    # the initial loop predicted from its own data: J and J0 the same, over the same stretch
    assert m["predicted_J"] == pytest.approx(m["predicted_J0"], rel=1e-3) and "predicted_J_hi" in m
    line = f"overshoot {m['predicted_overshoot_pct']:.3g} % [{m['predicted_overshoot_pct_lo']:.3g}, "
    assert rec["verdict"] == "no_better" and any("not below the initial controller's predicted J0" in r
                                                 for r in rec["reasons"]), rec["reasons"]
    assert line in rec["notes"][[n.startswith("predicted ") for n in rec["notes"]].index(True)]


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
    """The docs' study: G1-G9 + 0.2 s delay, two 40 s experiments, 10 noise seeds."""
    from pipeline.tools.prediction_study import FIGURES, claims, judge_rows, study

    df = study("g", seeds=range(10), jobs=2)
    assert len(df) == 9 * 2 * 10 * 2
    c = claims(df)
    assert c["stability_right"] == 1.0 and c["false_improved"] == 0
    assert c["reported"] >= 0.9 and c["right"] >= 0.95 and c["covered"] >= 0.9, c
    j = judge_rows(df)
    for kind in ("closed_square", "open_prbs"):
        pick = (df["kind"] == kind) & (df["controller"] == "initial PI")
        for k in FIGURES:
            status = j.loc[pick, f"{k}_status"]
            judged = status.isin(["right", "wrong"])
            assert (status[judged] == "right").mean() >= 0.9, (kind, k)
            assert j.loc[pick, f"{k}_covered"].dropna().mean() >= 0.85, (kind, k)


@pytest.mark.slow
def test_the_extended_prediction_study_meets_its_claims():
    """The docs' extended study: resonant, non-minimum-phase, integrating, dead-time and stiff plants,
    square-wave and PRBS records, 10 seeds, three controllers each: at least 90 % of the figures
    whose truth is defined are reported, 95 % of those within tolerance, 90 % of the truths inside
    their bands, stability right in every run, and no recorded-data verdict "improved" where the
    tuned loop's true J is not below J0."""
    from pipeline.tools.prediction_study import claims, study

    df = study("extended", seeds=range(10), jobs=2)
    assert len(df) == 5 * 2 * 10 * 3
    assert set(df["plant"]) == {"resonant", "nonminimum_phase", "integrating", "dead_time", "stiff"}
    c = claims(df)
    assert c["reported"] >= 0.9 and c["right"] >= 0.95 and c["covered"] >= 0.9, c
    assert c["stability_right"] == 1.0 and c["false_improved"] == 0, c
    closed = df[df["kind"].str.startswith("closed")]
    assert closed["recorded_verdict"].notna().all()
    worse = closed[(closed["controller"] != "initial PI") & ~(closed["J"] < closed["J0"])]
    assert len(worse) > 0 and (worse["recorded_verdict"] != "improved").all()  # (the claim is not empty)


def test_vtiger_finds_the_step_in_a_square_wave_record_and_names_a_short_one(run):
    doc, _ = run("method=vtiger", "data=square", "data.period=40", "data.duration=80", "optimiser.iters=10")
    assert doc["status"] == "ok", doc["error"]
    assert any(n.startswith("V-Tiger used the step of r at t = 0 s") for n in doc["notes"]), doc["notes"]
    bad, _ = run("method=vtiger", "data=square", "data.period=4", "data.duration=40", "optimiser.iters=5",
                 expect_fail=True)
    assert "the step segment V-Tiger used is 2 s long, where r changes again" in bad["error"]


def test_steiglitz_mcbride_continued_equals_its_iterations_from_scratch_and_the_fit_recovers_the_plant():
    """The model search continues the delay scan's estimates (3 iterations, then 5 more): bit for bit
    the 8 iterations from scratch; and the OE fit of noisy PRBS data recovers G = 0.2 q^-3 / (1 - 0.8 q^-1)."""
    from methods.predict.parametric import _start, fit_oe

    rng = np.random.default_rng(4)
    u = np.repeat(rng.choice([-1.0, 1.0], 400), 10)
    g = DiscreteTF(np.array([0.0, 0.0, 0.0, 0.2]), np.array([1.0, -0.8]), 0.01)
    y = g.filter(u) + 0.01 * rng.standard_normal(u.size)
    for n, d in ((1, 3), (2, 3), (3, 1)):
        np.testing.assert_array_equal(_start(u, y, n, d, 5, _start(u, y, n, d, 3)), _start(u, y, n, d, 8))
    model = fit_oe(u, y, 0.01)
    assert (model.order, model.delay) == (1, 3)
    np.testing.assert_allclose([model.b[0], model.f[1]], [0.2, -0.8], atol=5e-3)


def test_the_band_models_figures_in_one_batch_equal_each_models_own():
    """The band's models are judged together (K's frequency response once, their step figures in
    one call): bit for bit what each model's own ``model_figures`` gives, a model with a delay, one
    whose loop is unstable and one without a steady state among them."""
    from methods.predict.common import models_figures

    k = pid(0.01).tf(np.array([0.6, 0.38, 0.24]))
    gs = [DiscreteTF(np.array([0.0, 0.02, 0.015]), np.array([1.0, -1.6, 0.64]), 0.01),
          DiscreteTF(np.concatenate([np.zeros(30), [0.05]]), np.array([1.0, -0.95]), 0.01),
          DiscreteTF(np.array([0.0, 3.0]), np.array([1.0, -0.5]), 0.01),  # (too much gain)
          DiscreteTF(np.array([0.0, 0.01]), np.array([1.0, -1.0]), 0.01)]  # (an integrator)
    batch = models_figures(gs, k, 1500)
    assert [f["closed_loop_stable"] for f, _, _ in batch] == [1.0, 0.0, 0.0, 1.0]
    for g, (figs, y, u) in zip(gs, batch, strict=True):
        own, y1, u1 = model_figures(g, k, 1500)
        assert figs == own and ("phase_margin_deg" in own or not own["closed_loop_stable"])
        np.testing.assert_array_equal(y, y1)
        np.testing.assert_array_equal(u, u1)


def test_the_output_error_simulation_shifts_by_the_delay_as_the_delayed_filter_does():
    """q^{-d} B/F u computed as B/F u shifted by d samples equals the filter with d leading zeros."""
    from scipy import signal

    from methods.predict.parametric import _simulate

    u = np.random.default_rng(2).standard_normal(3000)
    theta = np.array([0.02, 0.015, -1.6, 0.64])
    for d in (0, 1, 57):
        direct = signal.lfilter(np.concatenate([np.zeros(d), theta[:2]]), np.concatenate([[1.0], theta[2:]]), u)
        np.testing.assert_allclose(_simulate(theta, 2, d, u), direct, rtol=1e-12, atol=1e-13)
        assert np.all(_simulate(theta, 2, d, u)[:d] == 0.0)


def test_the_model_search_s_roots_are_numpy_s_to_the_last_bit():
    """The Steiglitz–McBride step reflects unstable poles from the companion matrix's eigenvalues,
    built as ``np.roots`` builds it: the same roots, bit for bit, on 800 random monic polynomials of
    degree 1–4 (and a zero last coefficient, handed to ``np.roots`` itself)."""
    from methods.predict.parametric import _roots

    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 4):
        for _ in range(200):
            f = np.concatenate([[1.0], rng.normal(0, 2, n)])
            np.testing.assert_array_equal(_roots(f), np.roots(f))
    np.testing.assert_array_equal(_roots(np.array([1.0, -0.5, 0.0])), np.roots(np.array([1.0, -0.5, 0.0])))

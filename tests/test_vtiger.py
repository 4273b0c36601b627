"""V-Tiger (the V-Tiger paper): virtual responses, figures, margins, PSO, presets."""

from __future__ import annotations

import json
import logging
import os

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from helpers import cli
from methods.core.analysis import closed_loop_poles, frequency_margins
from methods.core.bounds import Bounds
from methods.core.controllers import pid
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
from methods.core.problem import Problem
from methods.core.step import step_figures
from methods.optim.pso import PSO
from methods.vtiger import periodic_extension, tail_continuation, virtual_response
from pipeline.stages.loop import closed_loop
from plants.linear import LinearPlant

TS = 0.01
ZN = np.array([0.6, 0.6 / 1.5708, 0.6 * 0.3927])  # eq (22)
G1 = ([64.0], [1.0, 8.0, 24.0, 32.0, 16.0])


def g1_experiment(duration=100.0):
    plant = LinearPlant(*G1, sample_time=TS)
    n = int(duration / TS)
    r = np.ones(n)
    d = closed_loop(plant, pid(TS).tf(ZN), r)
    return plant, Experiment(ts=TS, t=np.arange(n) * TS, r=r, u=d.u, y=d.y)


def test_periodic_extension_eq2():
    x = np.array([0.0, 1.0, 3.0, 4.0])
    np.testing.assert_array_equal(periodic_extension(x), [0, 1, 3, 4, 4, 3, 1, 0])


def test_tail_continuation_completes_an_exponential_tail():
    k = np.arange(400)
    x = 1.0 - 0.3 * 0.99 ** k
    cont = tail_continuation(x, 2000)
    np.testing.assert_allclose(cont, 1.0 - 0.3 * 0.99 ** np.arange(400, 2400), atol=1e-12)
    np.testing.assert_array_equal(tail_continuation(np.ones(50), 5), np.ones(5))


_plant, _exp = g1_experiment(100.0)
_g = _plant.model


@settings(max_examples=25, deadline=None)
@given(kp=st.floats(0.0, 1.2), ki=st.floats(0.05, 0.76), kd=st.floats(0.0, 0.47))
def test_virtual_response_equals_true_closed_loop(kp, ki, kd):
    """For any stabilising PID that settles within the data, the virtual response is the true one."""
    theta = np.array([kp, ki, kd])
    c = pid(TS).tf(theta)
    poles = closed_loop_poles(_g, c)
    assume(np.max(np.abs(poles)) <= 0.9985 and np.all(np.abs(np.roots(c.num_z)) < 1))  # settles within ~7 s, A4
    vr = virtual_response(np.concatenate([[0.0], _exp.u]), np.concatenate([[0.0], _exp.y]),
                          np.concatenate([[0.0], _exp.r]), pid(TS), theta, TS)
    true = closed_loop(_plant, c, _exp.r)
    np.testing.assert_allclose(vr.y[0, 1:], true.y, atol=1e-5)
    np.testing.assert_allclose(vr.u[0, 1:], true.u, atol=1e-5 * max(1.0, np.abs(true.u).max()))


def test_batched_loop_equals_the_reference_implementation():
    """VirtualLoop (the optimiser's odd-bin path) gives virtual_response's numbers (eqs 7–9)."""
    from methods.vtiger import VirtualLoop

    u00, y00, r00 = (np.concatenate([[0.0], x[:3000]]) for x in (_exp.u, _exp.y, _exp.r))
    pop = ZN * np.random.default_rng(0).uniform(0.3, 1.7, (8, 3))
    ref = virtual_response(u00, y00, r00, pid(TS), pop, TS, hold=1)
    y, u = VirtualLoop(u00, y00, r00, pid(TS), TS, hold=1, single=False).response(pop)
    np.testing.assert_allclose(y, ref.y, atol=1e-10)
    np.testing.assert_allclose(u, ref.u, atol=1e-10 * np.abs(ref.u).max())


def test_step_figures_equal_python_control():
    import control

    t = np.arange(3000) * TS
    rng = np.random.default_rng(0)
    ys = []
    for _ in range(6):
        z, w = rng.uniform(0.2, 0.9), rng.uniform(1, 4)
        ys.append(1 - np.exp(-z * w * t) * (np.cos(w * np.sqrt(1 - z * z) * t) + z / np.sqrt(1 - z * z) * np.sin(w * np.sqrt(1 - z * z) * t)))
    figs = step_figures(t, np.array(ys))
    for i, y in enumerate(ys):
        info = control.step_info(y, timepts=t, final_output=float(np.mean(y[-60:])))
        assert figs["overshoot_pct"][i] == pytest.approx(info["Overshoot"], rel=1e-9)
        assert figs["settling_time_s"][i] == pytest.approx(info["SettlingTime"])
        assert figs["rise_time_s"][i] == pytest.approx(info["RiseTime"])


def test_frequency_margins_equal_python_control():
    import control

    w = np.logspace(-2, np.log10(np.pi / TS * 0.999), 6000)
    for theta in (ZN, np.array([0.36, 0.25, 0.2]), np.array([1.0, 0.5, 0.1])):
        c = pid(TS).tf(theta)
        lw = _g.freqresp(w) * c.freqresp(w)
        gm, pm = frequency_margins(lw[None, :], w)
        ref_gm, ref_pm, *_ = control.stability_margins(control.frd(lw, w))
        assert gm[0] == pytest.approx(20 * np.log10(ref_gm), abs=0.02)
        assert pm[0] == pytest.approx(ref_pm, abs=0.05)


def test_pso_deterministic_bounded_and_quiet(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    root = logging.getLogger()
    handlers = list(root.handlers)
    cost = lambda x: np.sum((x - np.array([0.3, -0.2])) ** 2, axis=1)
    b = Bounds(np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    problem = Problem("test", ("x0", "x1"), np.zeros(2), bounds=b, cost=cost)
    a = PSO(n_particles=20, iters=40, seed=3).solve(problem)
    again = PSO(n_particles=20, iters=40, seed=3).solve(problem)
    np.testing.assert_array_equal(a.x, again.x)
    np.testing.assert_allclose(a.x, [0.3, -0.2], atol=1e-2)
    assert np.all(np.diff(a.history) <= 0) and a.history.size == 40
    assert root.handlers == handlers  # pyswarms did not reconfigure the root logger
    assert not os.listdir(tmp_path)  # nor write report.log here
    with pytest.raises(ConfigError, match="bounds: lb > ub"):
        Bounds.from_config({"lb": [1, 0], "ub": [0, 1]}, ["KP", "KI"])
    with pytest.raises(ConfigError, match="PSO needs finite lb and ub"):
        PSO().solve(Problem("test", ("x0", "x1"), np.zeros(2), cost=cost))


def test_vtiger_on_g1_true_loop_meets_the_constraints(run):
    doc, out = run("plant=g1", "method=vtiger", "data.duration=60", "optimiser.iters=25")
    assert doc["status"] == "ok", doc["error"]
    m = doc["metrics"]
    assert m["virtual_error_max"] < 1e-5
    assert m["overshoot_pct"] <= 3.0 and m["gain_margin_db"] >= 3.0 and m["phase_margin_deg"] >= 20.0
    assert m["settling_time_s"] < m["initial_virtual_settling_time_s"]
    assert m["virtual_settling_time_s"] == pytest.approx(m["settling_time_s"], abs=0.011)
    assert m["virtual_gain_margin_db"] == pytest.approx(m["gain_margin_db"], abs=0.05)


def test_vtiger_warns_on_unsteady_data_and_refuses_on_request(run, capsys):
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=2", "optimiser.iters=3", expect_fail=True)
    assert "the step data is 2 s long, too short for V-Tiger" in doc["error"]
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=1.5", "optimiser.iters=3", "method.rest_tolerance=1")
    assert doc["status"] == "ok", doc["error"]
    assert any("not in steady state at its end" in n for n in doc["notes"])
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=3", "method.require_steady_state=true",
                 expect_fail=True)
    assert "y00 is not in steady state at its end" in doc["error"] or "u00 is not" in doc["error"]


@pytest.mark.parametrize("overrides,match", [
    (["acquire.initial_params={KP:0.3,KI:0.2,KD:-0.002}"], "inverse K^-1 is unstable"),
    (["method.bounds={lb:[1,0,0],ub:[0,1,1]}"], "method.bounds: lb > ub for KP"),
    (["optimiser=least_squares"], "optimiser: least_squares solves criteria linear in the parameters; vtiger's is not"),
    (["method.length_s=-1"], "method.length_s: must be a positive number"),
])
def test_vtiger_bad_input(run, capsys, overrides, match):
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=20", *overrides, expect_fail=True)
    assert match in doc["error"], doc["error"]


def test_virtual_prediction_for_recorded_step_data(run):
    """Any method's tuned controller on recorded step data gets predicted figures, labelled so."""
    doc, out = run("plant=g1", "data.duration=40")
    rec, _ = run("plant=recorded", f"plant.path={out / 'experiment.csv'}")
    assert rec["status"] == "ok", rec["error"]
    assert rec["metrics"]["predicted_settling_time_s"] == pytest.approx(doc["metrics"]["settling_time_s"], abs=0.02)
    assert rec["metrics"]["predicted_overshoot_pct"] == pytest.approx(doc["metrics"]["overshoot_pct"], abs=0.05)
    assert any("predicted" in n for n in rec["notes"])


@pytest.mark.cli
@pytest.mark.slow
def test_g1_g9_claims_on_the_true_loop(tmp_path):
    """The preset on two seeds of the optimiser: every plant meets the constraints on its true loop
    and settles faster than the ZN loop, and the virtual response predicts it."""
    res = cli("pipeline", "-m", "experiment=vtiger_g1_g9", "seed=0,1", "hydra/launcher=joblib", cwd=tmp_path,
              timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    docs = [json.loads(p.read_text()) for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json")]
    assert len(docs) == 18
    for d in docs:
        m, where = d["metrics"], (d["plant"], d["seed"])
        assert m["feasible"] == 1.0, where
        assert m["overshoot_pct"] <= 3.0, where
        assert m["settling_time_s"] < min(m["initial_settling_time_s"], m["initial_virtual_settling_time_s"]), where
        assert m["gain_margin_db"] >= 3.0 and m["phase_margin_deg"] >= 20.0, where
        assert m["virtual_error_max"] < 2e-3, where


def test_dc_motor_preset_beats_zn_with_the_noise_on(run):
    """Section 4: with 0.3 rpm noise, 8-bit PWM and the 12-bit ADC on, V-Tiger improves both the
    overshoot and the settling time of the ZN loop, judged on the true (noise-free) output of the
    simulated loop, within the constraints; its virtual response predicts that loop."""
    doc, out = run("experiment=vtiger_dc_motor", "plant=dc_motor", "method=vtiger")
    assert doc["status"] == "ok", doc["error"]
    m = doc["metrics"]
    assert m["feasible"] == 1.0
    assert m["overshoot_pct"] < m["initial_overshoot_pct"] / 2 and m["overshoot_pct"] <= 3.0
    assert m["settling_time_s"] < 0.6 * m["initial_settling_time_s"]
    assert m["gain_margin_db"] >= 3.0 and m["phase_margin_deg"] >= 20.0
    assert m["virtual_settling_time_s"] == pytest.approx(m["settling_time_s"], abs=0.03)
    assert m["virtual_error_max"] < 0.2  # rpm: the width of the 2 % band of the 10 rpm step
    assert 2.0 < m["virtual_band_hz"] < 50.0  # margins judged below where the noise decides G
    assert "measured_settling_time_s" in m and "initial_measured_overshoot_pct" in m
    cols = open(out / "validation.csv").readline().strip().split(",")
    assert {"y_true", "y_virtual"} <= set(cols)
    # the 50 runs are written as recorded data (a run column), and tuning them again as recorded
    # data gives the same controller, with the virtual prediction in place of a validation run
    rec, _ = run("experiment=vtiger_dc_motor", "plant=recorded", f"plant.path={out / 'experiment.csv'}", "method=vtiger")
    assert rec["status"] == "ok", rec["error"]
    assert rec["params"] == doc["params"]
    assert rec["metrics"]["predicted_settling_time_s"] == pytest.approx(m["virtual_settling_time_s"], abs=1e-9)
    assert rec["metrics"]["initial_overshoot_pct"] == pytest.approx(m["initial_measured_overshoot_pct"], rel=1e-9)


def test_dc_motor_wrap_check_is_not_decided_by_the_noise(run):
    """Seed 8 of the preset: judged on the last sample of the period (which carries the data's
    noise), every good candidate was refused as wrapping around and no candidate was feasible;
    averaged over the steady window, the check sees only a loop that has not settled."""
    doc, _ = run("experiment=vtiger_dc_motor", "plant=dc_motor", "method=vtiger", "seed=8", "validate.repeats=10")
    m = doc["metrics"]
    assert m["feasible"] == 1.0 and m["virtual_overshoot_pct"] <= 3.0
    assert m["settling_time_s"] < 0.6 * m["initial_settling_time_s"] and m["overshoot_pct"] <= 3.0
    assert not any("no candidate met" in n for n in doc["notes"])


def test_dc_motor_without_noise_is_exact(run):
    """Without noise and quantisation the virtual response is exact and V-Tiger beats ZN."""
    doc, _ = run("experiment=vtiger_dc_motor", "plant=dc_motor", "method=vtiger", "plant.input_bits=0",
                 "plant.noise_std_rpm=0", "plant.adc_bits=0", "acquire.repeats=1", "validate.repeats=1",
                 "optimiser.iters=20", "method.prefilter=[remove_offset]", "method.max_frf_error=null")
    assert doc["status"] == "ok", doc["error"]
    m = doc["metrics"]
    assert m["virtual_error_max"] < 1e-6
    assert m["settling_time_s"] < m["initial_settling_time_s"]
    assert m["overshoot_pct"] <= 3.0
    assert "measured_settling_time_s" not in m  # nothing to tell apart without noise


def test_dc_motor_preset_starts_from_the_zn_pid_of_its_plant():
    """The preset's initial gains are the ultimate-sensitivity ZN rule applied to the motor model."""
    import control
    from hydra.utils import instantiate

    from helpers import compose

    cfg = compose(["experiment=vtiger_dc_motor"])
    gm, _, wpc, _ = control.margin(instantiate(cfg.plant).linear_model().to_control())
    ku, tu = gm, 2 * np.pi / wpc
    kp = 0.6 * ku
    init = cfg.controller.initial_params  # (controller=pid_dc_motor, which plant=dc_motor picks)
    np.testing.assert_allclose([init.KP, init.KI, init.KD], [kp, kp / (tu / 2), kp * tu / 8], rtol=2e-3)


def _noisy_step_runs(runs, sigma, seed, n=600, k_step=100):
    """Open-loop step runs of a first-order lag with white output noise: (u (R, n), y (R, n), G)."""
    from scipy import signal

    b, a = [0.0, 0.1], [1.0, -0.9]  # G(z) = 0.1 z^-1 / (1 - 0.9 z^-1)
    u = np.zeros(n)
    u[k_step:] = 1.0
    y = signal.lfilter(b, a, u)
    rng = np.random.default_rng(seed)
    return np.tile(u, (runs, 1)), y + sigma * rng.standard_normal((runs, n)), (b, a)


def test_steady_levels_remove_the_endpoint_noise_from_the_extension():
    """Eq (3) anchors the mirror on single samples, whose noise becomes a square wave over the period
    (a 1/omega error in every bin); the mean of the steady end and of the rest removes it."""
    from methods.vtiger import extend, steady_levels

    x = np.array([0.0, 1.0, 3.0, 4.0, 4.0])
    np.testing.assert_array_equal(periodic_extension(x, *steady_levels(x, 1, 1)), periodic_extension(x))
    errors = {"eq3": [], "levels": []}
    w = 2 * np.pi / 1200  # the fundamental of the 1200-sample period
    for seed in range(20):
        u, y, (b, a) = _noisy_step_runs(1, 0.05, seed)
        g_true = (b[1] * np.exp(-1j * w)) / (1 - 0.9 * np.exp(-1j * w))
        for key, levels in (("eq3", None), ("levels", steady_levels(y[0], 100, 300))):
            g = np.fft.rfft(extend(y[0], 0, levels))[1] / np.fft.rfft(extend(u[0], 0))[1]
            errors[key].append(abs(g / g_true - 1))
    assert np.sqrt(np.mean(np.square(errors["levels"]))) < 0.25 * np.sqrt(np.mean(np.square(errors["eq3"])))


def test_frf_relative_error_matches_the_scatter_of_the_estimate():
    """The error of G predicted from one set of runs equals the scatter of G over independent sets."""
    from methods.vtiger import extend, frf_relative_error, steady_levels

    bins = np.array([1, 9, 25])  # where the error is small enough for the linearisation (< 0.5)
    predicted, estimates = [], []
    for seed in range(60):
        u, y, (b, a) = _noisy_step_runs(10, 0.2, seed)
        predicted.append(frf_relative_error(u, y, 100, 300, 0)[bins])
        ym, um = y.mean(axis=0), u.mean(axis=0)
        ym = ym - ym[:100].mean()
        estimates.append(np.fft.rfft(extend(ym, 0, steady_levels(ym, 100, 300)))[bins] / np.fft.rfft(extend(um, 0))[bins])
    w = 2 * np.pi * bins / 1200
    g_true = 0.1 * np.exp(-1j * w) / (1 - 0.9 * np.exp(-1j * w))
    actual = np.sqrt(np.mean(np.abs(np.array(estimates) / g_true - 1) ** 2, axis=0))
    np.testing.assert_allclose(np.mean(predicted, axis=0), actual, rtol=0.3)
    assert actual[-1] > 20 * actual[0]  # and it grows with frequency, as the step's spectrum falls


def test_true_output_is_the_measurement_without_its_noise():
    """Both simulation paths record y_true, and y - y_true is exactly the plant's noise sequence."""
    for limits in (None, (-50.0, 50.0)):  # the vectorised path, and the stepwise one (a saturation)
        plant = LinearPlant(*G1, sample_time=TS, noise_std=0.01, seed=4, input_limits=limits)
        d = closed_loop(plant, pid(TS).tf(ZN), np.ones(500), seed=4)
        np.testing.assert_allclose(d.y - d.y_true, plant.noise(500, 4), atol=1e-12)


@pytest.mark.parametrize("overrides,match", [
    (["method.steady_window_s=-1"], "method.steady_window_s: must be a positive number"),
    (["method.steady_window_s=30"], "method.steady_window_s: 30.0 s is longer than the data"),
    (["method.max_frf_error=0"], "method.max_frf_error: must be a positive number, got 0"),
])
def test_vtiger_noise_options_bad_input(run, capsys, overrides, match):
    doc, _ = run("plant=g1", "method=vtiger", "data.duration=20", "optimiser.iters=2", *overrides, expect_fail=True)
    assert match in doc["error"], doc["error"]

def test_nyquist_count_tells_stable_loops_of_an_unstable_plant():
    """G unstable (one pole at s = 1): the encirclements of -1 by G(jw)K(jw) from the data decide
    closed-loop stability exactly as the true closed-loop poles do."""
    from methods.vtiger.method import VTiger

    plant = LinearPlant([2.0], [0.5, 0.5, -1.0], sample_time=TS)  # 2 / ((s - 1)(0.5 s + 1))
    theta0 = np.array([2.0, 1.0, 0.3])
    d = closed_loop(plant, pid(TS).tf(theta0), np.ones(3000))
    exp = Experiment(ts=TS, t=np.arange(3000) * TS, r=np.ones(3000), u=d.u, y=d.y)
    pop = theta0 * np.random.default_rng(0).uniform(0, 3, (200, 3))
    vt = VTiger(open_loop_unstable_poles=1)
    ev = vt.evaluate(vt.step.prepare(exp, pid(TS)), pop, precise=True)
    true = np.array([np.abs(closed_loop_poles(plant.model, pid(TS).tf(t))).max() < 1 for t in pop])
    assert 0.05 < 1 - true.mean() < 0.95  # both kinds are there
    np.testing.assert_array_equal(ev["ok"], true)


def test_optimiser_path_gives_the_precise_figures_and_skips_loops_without_margins():
    """The search's block-wise single-precision figures are the double-precision ones, and
    candidates failing the margins get no time response (NaN) and rank below all that pass."""
    from methods.vtiger.method import VTiger

    vt = VTiger()
    pop = ZN * np.random.default_rng(1).uniform(0.0, 2.0, (40, 3))
    model = vt.step.prepare(_exp, pid(TS))
    fast = vt.evaluate(model, pop)
    slow = vt.evaluate(model, pop, precise=True)
    timed = fast["timed"]
    assert 0 < timed.sum() < timed.size
    np.testing.assert_array_equal(timed, (slow["gain_margin_db"] >= 3) & (slow["phase_margin_deg"] >= 20) & slow["a4"])
    valid = timed & (slow["wrap"] <= 1)  # (a loop still creeping at the end crosses its band anywhere)
    assert valid.sum() >= 5
    # (one sample; a late crossing of the band by a slowly creeping tail moves with float32 rounding)
    np.testing.assert_allclose(fast["settling_time_s"][valid], slow["settling_time_s"][valid], rtol=3e-3, atol=0.011)
    # (float32 loses ~1e-3 of the step near a lightly damped closed-loop resonance, where r1 is
    # a small difference of large terms; the 3 % limit is decided to within 0.05 %)
    np.testing.assert_allclose(fast["overshoot_pct"][valid], slow["overshoot_pct"][valid], atol=0.05)
    # the wrap-around decision is the same (float32 resolves the residual at the end of the period
    # to ~2e-4 of the step, a fifth of the tolerance: candidates near the limit may go either way)
    clear = timed & (np.abs(np.log(np.maximum(slow["wrap"], 1e-9))) > np.log(1.5))
    np.testing.assert_array_equal((fast["wrap"] > 1)[clear], (slow["wrap"] > 1)[clear])
    assert np.all(np.isnan(fast["overshoot_pct"][~timed]))
    cost = vt.batch_cost(model)(pop)
    settles = timed & (fast["wrap"] <= 1)
    assert cost[~timed].min() > cost[settles].max()  # (loops that wrap around rank lower still)
    assert cost[~timed].max() < cost[timed & ~settles].min()


def test_window_drift_tells_a_creeping_tail_from_noise():
    """steady_window_s must cover a steady stretch: a tail still creeping is reported, noise is not."""
    from methods.vtiger import window_drift

    t = np.arange(1000) * 0.01
    rng = np.random.default_rng(0)
    creeping = 1.0 - np.exp(-t / 3.0)
    assert window_drift(creeping, 500, "y00") and "y00 drifts by" in window_drift(creeping, 500, "y00")[0]
    settled = np.where(t < 1.0, t, 1.0) + 0.05 * rng.standard_normal(t.size)
    assert window_drift(settled, 500, "y00") == []

"""Online FRIT-RLS, 1-DOF (section III of the FRIT-RLS paper)."""

from __future__ import annotations

import numpy as np
import pytest

from methods.core.analysis import characteristic_polynomial
from methods.core.controllers import pid
from methods.core.errors import ConfigError
from methods.core.experiment import Experiment
from methods.core.seeds import Streams
from methods.core.transfer import DiscreteTF
from methods.frit import FRITLS
from methods.frit_rls import FRITRLS, FRITRLS2DOF, RLS, weighted_least_squares
from methods.optim.least_squares import LeastSquares
from pipeline.data.sources import Square
from pipeline.stages.loop import closed_loop
from pipeline.stages.tune import tune_online
from plants.linear import LinearPlant


def test_rls_equals_batch_weighted_least_squares():
    rng = np.random.default_rng(0)
    xi = rng.normal(size=(500, 3))
    d = xi @ np.array([1.0, -2.0, 0.5]) + 0.1 * rng.normal(size=500)
    theta0, gamma, lam = np.array([0.3, 0.1, -0.2]), 10.0, 0.98
    rls = RLS(theta0, gamma, lam)
    for k in range(500):
        rls.update(xi[k], d[k])
    np.testing.assert_allclose(rls.theta, weighted_least_squares(xi, d, theta0, gamma, lam), atol=1e-8)


def test_the_unrolled_three_gain_update_is_the_general_one_to_the_bit():
    """The PID's RLS step (its loops written out) gives the general update's θ̂ and P exactly, with
    λ < 1 over a long run where any change in the order of the operations would show."""
    rng = np.random.default_rng(3)
    xi, d = rng.normal(size=(3000, 3)), rng.normal(size=3000)
    fast, general = RLS(np.array([0.3, 0.1, -0.2]), 50.0, 0.99), RLS(np.array([0.3, 0.1, -0.2]), 50.0, 0.99)
    assert "update" in vars(fast)  # (the written-out step is the one bound; RLS.update below the general one)
    for k in range(3000):
        fast.update(xi[k].tolist(), float(d[k]))
        RLS.update(general, xi[k].tolist(), float(d[k]))
    assert fast.theta == general.theta and fast.p == general.p
    assert fast.p[0][2] == fast.p[2][0]  # (P mirrored: symmetric in floating point)


@pytest.mark.parametrize("nonnegative", [True, False])
def test_the_written_out_pid_step_is_the_general_one_to_the_bit(nonnegative):
    """The 1-DOF PID's tuner step (its loops over the three gains written out) gives the general
    step's u and gains exactly, online and frozen, with gains that the data drives below zero."""
    rng = np.random.default_rng(5)
    r, y = rng.normal(size=3000), rng.normal(size=3000) * 3.0
    method = FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}, lam=0.99, alpha=0.3, nonnegative=nonnegative,
                     compensator_a=2.0)
    c = pid(1e-3, form="filtered", tau=0.1)
    for frozen in (False, True):
        fast, general = method.tuner(c, np.array([1.0, 1.0, 0.1]), frozen=frozen), \
            method.tuner(c, np.array([1.0, 1.0, 0.1]), frozen=frozen)
        general.step = general._stepper(general=True)
        assert fast.step.__qualname__.startswith("OnlineTuner._stepper3")  # (the written-out one is bound)
        u_fast = [fast.step(rk, yk) for rk, yk in zip(r.tolist(), y.tolist())]
        u_general = [general.step(rk, yk) for rk, yk in zip(r.tolist(), y.tolist())]
        assert u_fast == u_general and fast.history == general.history
        if not frozen:  # (the data drove a gain below zero: clipped to 0, or kept negative)
            lowest = min(min(h) for h in fast.history)
            assert lowest == 0.0 if nonnegative else lowest < 0.0


def test_forgetting_factor_tracks_a_parameter_jump():
    rng = np.random.default_rng(1)
    xi = rng.normal(size=(2000, 2))
    truth = np.where(np.arange(2000)[:, None] < 1000, [1.0, 2.0], [3.0, -1.0])
    d = np.sum(xi * truth, axis=1)
    forget, keep = RLS(np.zeros(2), 100.0, 0.98), RLS(np.zeros(2), 100.0, 1.0)
    for k in range(2000):
        forget.update(xi[k], d[k])
        keep.update(xi[k], d[k])
    np.testing.assert_allclose(forget.theta, [3.0, -1.0], atol=1e-6)
    assert np.max(np.abs(np.array(keep.theta) - [3.0, -1.0])) > 0.5  # infinite memory averages both


def _ideal_linear(theta_star):
    ts = 1e-3
    plant = LinearPlant([3.0], [0.004, 1.0, 0.0], sample_time=ts)
    c = pid(ts, form="filtered", tau=0.1)
    cs = c.tf(theta_star)
    m = DiscreteTF(np.convolve(plant.model.b, cs.b), characteristic_polynomial(plant.model, cs), ts)
    return plant, c, m


def test_online_loop_converges_to_the_offline_least_squares_gains():
    """On a linear plant whose ideal PID lies in the class, online RLS and offline FRIT-LS agree."""
    theta_star = np.array([8.0, 2.0, 0.3])
    plant, c, m = _ideal_linear(theta_star)
    source = Square(amplitude=4.5, period=2.0, duration=12.0)
    t, r = source.generate(1e-3)
    d0 = closed_loop(plant, c.tf([1.0, 1.0, 0.1]), r)
    offline = FRITLS(m).tune(Experiment(ts=1e-3, t=t, r=r, u=d0.u, y=d0.y), c, LeastSquares()).theta
    method = FRITRLS(m, gamma=1e4, lam=1.0, alpha=5e-3)
    _, res = tune_online(method, plant, source, c, np.array([1.0, 1.0, 0.1]), Streams(0))
    np.testing.assert_allclose(offline, theta_star, rtol=1e-5)
    np.testing.assert_allclose(res.theta, offline, rtol=2e-3)
    assert res.trace.sse_periods[-1] < res.trace.sse_periods[0] / 100


@pytest.mark.parametrize("kwargs,match", [({"lam": 1.5}, r"lam: must be a number in \(0, 1\], got 1.5"),
                                          ({"lam": 0.0}, r"lam: must be a number in \(0, 1\], got 0.0"),
                                          ({"alpha": 0.0}, r"alpha: must be a number in \(0, 1\], got 0.0"),
                                          ({"alpha": 2.0}, r"alpha: must be a number in \(0, 1\], got 2.0"),
                                          ({"gamma": 0.0}, "gamma: must be a positive number, got 0.0")])
def test_bad_settings(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}, **kwargs)


def test_paper_preset_runs_and_learns_before_the_load(run):
    doc, _ = run("experiment=frit_rls_1dof", "plant=usm", "method=frit_rls", "data.duration=26")
    assert doc["status"] == "ok", doc["error"]
    m = doc["metrics"]
    assert m["sse_last_period"] < m["sse_first_period"] / 5
    assert min(doc["params"].values()) >= 0.0
    assert run.mlflow_run(doc["mlflow_run_id"]).data.metrics["sse_last_period"] == pytest.approx(m["sse_last_period"], rel=1e-5)


def test_two_dof_feedforward_recovers_an_fir_in_class():
    """2-DOF on a linear plant: with C_ff* = M/G an FIR in ψ, RLS finds its taps (ξ = ψ y, d = M u)."""
    ts = 1e-3
    # G = 0.5 z^-1 / (1 - 0.6 z^-1), M = z^-1 (0.6 + 0.4 z^-1): C_ff* = M/G = (0.6 + 0.4 z^-1)(1 - 0.6 z^-1)/0.5
    plant = LinearPlant([0.5], [1.0, -0.6], ts=ts, sample_time=ts)
    m = DiscreteTF([0.0, 0.6, 0.4], [1.0], ts)
    target = np.array([1.2, 0.08, -0.48])
    from methods.core.controllers import fir

    c = fir(ts, order=2)
    method = FRITRLS2DOF(m, gamma=1e4, lam=1.0, alpha=2e-2, feedback_gain=0.3, period_s=0.4)
    source = Square(amplitude=1.0, period=0.2, duration=4.0)
    _, res = tune_online(method, plant, source, c, np.zeros(3), Streams(0))
    np.testing.assert_allclose(res.theta, target, atol=1e-3)
    assert res.metrics["sse_last_period"] < 1e-3 * res.metrics["sse_frozen_last_period"]


def test_two_dof_preset_reports_the_frozen_baseline(run):
    doc, _ = run("experiment=frit_rls_2dof", "plant=usm", "method=frit_rls_2dof", "controller=fir",
                 "data.duration=15")
    assert doc["status"] == "ok", doc["error"]
    m = doc["metrics"]
    assert "sse_frozen_last_period" in m and "J" in m
    assert set(doc["params"]) == {"a0", "a1", "a2"}


def test_one_dof_paper_claims_with_the_compensator():
    """The 80 s preset: SSE falls ≥ 5× before the load, recovers within 2× after it is imposed and
    removed, gains never negative."""
    from plants.usm import UltrasonicMotor

    plant = UltrasonicMotor(load_schedule=[[28.0, 48.0]])
    c = pid(1e-3, form="filtered", tau=0.1)
    method = FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}, compensator_a=20.0)
    _, res = tune_online(method, plant, Square(amplitude=4.5, period=5.0, duration=80.0), c, np.array([1.0, 1.0, 0.1]),
                         Streams(0))
    sse = res.trace.sse_periods
    pre_load = sse[4]  # 20–25 s, the last whole period before the load at 28 s
    assert pre_load < sse[0] / 5
    assert sse[6] > 10 * pre_load  # the load is felt
    assert sse[9] <= 2 * pre_load  # 45–50 s: recovered under load (removed at 48 s)
    assert sse[-1] <= 2 * pre_load  # 75–80 s: recovered after the load is removed
    assert np.min(res.trace.gains) >= 0.0


def test_two_dof_loop_controller_is_the_frozen_tuner():
    """Validate closes the 2-DOF loop as u = C_r r − C_y y with C_r = C_ff + K_P M, C_y = K_P: the same
    loop as the tuner with its gains frozen."""
    from methods.core.controllers import fir
    from pipeline.stages.loop import closed_loop, simulate
    from plants.usm import UltrasonicMotor

    ts = 1e-3
    m = {"num": [1.0], "den": [0.0025, 0.1, 1.0]}
    c = fir(ts, order=2)
    theta = np.array([30.0, -5.0, -20.0])
    method = FRITRLS2DOF(m, compensator_a=20.0)
    r = Square(amplitude=4.5, period=1.0, duration=3.0).generate(ts)[1]
    for plant in (LinearPlant([3.0], [0.004, 1.0, 0.0], sample_time=ts), UltrasonicMotor()):
        frozen = simulate(plant, method.tuner(c, theta, frozen=True), r, 0)
        loop = closed_loop(plant, method.loop_controller(c, theta), r, 0)
        np.testing.assert_allclose(loop.u, frozen[0], atol=1e-9)
        np.testing.assert_allclose(loop.y, frozen[1], atol=1e-9)


# -- the compiled online loop (pipeline.stages.compiled) equals the Python loop -------------------
COMPILED_CASES = {
    "1-DOF, compensator, load switching": ({"load_schedule": [[5.0, 12.0]]}, {"compensator_a": 20.0}, False),
    "1-DOF, noise, encoder, delay, resonance, quantum, stiction, ripple, regressor": (
        {"load": True, "noise_std": 0.05, "encoder_resolution": 0.01, "input_delay": 3, "resonance_hz": 40,
         "input_quantum": 0.1, "stiction": 0.2, "stick_speed": 1.0, "speed_ripple": 0.05},
        {"regressor_a": 15.0, "lam": 0.999}, False),
    "2-DOF feedforward": ({}, {"compensator_a": 20.0}, True),
}


@pytest.mark.parametrize("case", list(COMPILED_CASES))
def test_the_compiled_loop_equals_the_python_loop(case, monkeypatch):
    """u, y and every gain of the compiled kernel equal the Python loop's to the last bit, with every
    feature of the USM model on; the frozen companion too; DDTUNE_COMPILED=0 switches it off."""
    pytest.importorskip("numba")
    from methods.frit_rls import FRITRLS2DOF
    from pipeline.stages import compiled
    from pipeline.stages.loop import simulate
    from plants.usm import UltrasonicMotor

    plant_kw, method_kw, two_dof = COMPILED_CASES[case]
    ts = 1e-3
    t = np.arange(12000) * ts
    r = np.where((t // 2.5) % 2 == 0, 4.5, -4.5)
    c = pid(ts, form="filtered", tau=0.1)
    method = (FRITRLS2DOF if two_dof else FRITRLS)({"num": [1.0], "den": [0.0025, 0.1, 1.0]}, **method_kw)
    plant = UltrasonicMotor(**plant_kw)
    th0 = np.array([1.0, 1.0, 0.1])
    runs = {}
    for value in ("auto", "0"):
        monkeypatch.setenv(compiled.ENV, value)
        assert compiled.available() == (value == "auto")
        online, frozen = method.tuner(c, th0), method.tuner(c, th0, frozen=True)
        runs[value] = (*simulate(plant, online, r, 7)[:2], np.array(online.history), simulate(plant, frozen, r, 7)[1])
    for fast, slow in zip(runs["auto"], runs["0"]):
        np.testing.assert_array_equal(fast, slow)
    assert np.ptp(runs["0"][1]) > 0.1 and np.ptp(runs["0"][2][:, 0]) > 0  # (the loop moved, the gains adapted)


def test_a_tuner_that_has_stepped_is_not_compiled():
    """The kernel starts from θ₀: a tuner with a history runs in Python (and the USM is the kernel's only plant)."""
    from pipeline.stages.compiled import simulate_compiled
    from plants.linear import LinearPlant
    from plants.usm import UltrasonicMotor

    c = pid(1e-3, form="filtered", tau=0.1)
    tuner = FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}).tuner(c, np.array([1.0, 1.0, 0.1]))
    tuner.step(1.0, 0.0)
    assert tuner.kernel_spec() is None
    assert simulate_compiled(UltrasonicMotor(), tuner, np.ones(10), 0) is None
    fresh = FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}).tuner(c, np.array([1.0, 1.0, 0.1]))
    assert simulate_compiled(LinearPlant([1.0], [1.0, 1.0], sample_time=1e-3), fresh, np.ones(10), 0) is None

"""VRFT against its peers and against properties that a wrong implementation would break."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import signal

from methods.core.controllers import LinearController, pid
from methods.core.errors import ConfigError, DataError
from methods.core.experiment import Experiment
from methods.core.reference import ReferenceModel
from methods.core.transfer import DiscreteTF
from methods.optim.least_squares import LeastSquares
from methods.vrft import VRFT, ar_whitening_filter


def experiment(u, y, ts, y_iv=None):
    return Experiment(ts=ts, t=np.arange(u.size) * ts, r=u, u=u, y=y, y_iv=y_iv)


def test_pyvrft_own_case_exact():
    """pyvrft's example: G = 1/(z-0.9), Td = 0.2/(z-0.8), L = Td, square wave: theta = [0.2, -0.18]."""
    ts = 1.0
    g = DiscreteTF.from_z([1.0], [1.0, -0.9], ts)
    u = np.where((np.arange(200) // 25) % 2 == 0, 1.0, -1.0)
    y = g.filter(u)
    c = LinearController((DiscreteTF.from_z([1, 0], [1, -1], ts), DiscreteTF.from_z([1], [1, -1], ts)), ("a", "b"))
    td = {"num": [0.2], "den": [1, -0.8], "ts": ts}
    res = VRFT(td, filter=td).tune(experiment(u, y, ts), c, LeastSquares(), None)
    np.testing.assert_allclose(res.theta, [0.2, -0.18], atol=1e-12)


def test_pythonvrft_case():
    """PythonVRFT's test: G = 0.1/(z-0.9), step, M = 0.2/(z-0.8), L = M(1-M), basis [z^-1, z^-2, z^-3, z/(z+1)]."""
    ts = 0.01
    u = np.ones(1000)
    y = DiscreteTF.from_z([0.1], [1, -0.9], ts).filter(u)
    basis = (DiscreteTF.from_z([1], [1, 0], ts), DiscreteTF.from_z([1], [1, 0, 0], ts),
             DiscreteTF.from_z([1], [1, 0, 0, 0], ts), DiscreteTF.from_z([1, 0], [1, 1], ts))
    c = LinearController(basis, ("t1", "t2", "t3", "t4"))
    res = VRFT({"num": [0.2], "den": [1, -0.8], "ts": ts}, filter="m1m").tune(experiment(u, y, ts), c, LeastSquares(), None)
    np.testing.assert_allclose(res.theta, [1.93220784, -1.05808206, 1.26623764, 0.0088772], atol=1e-5)
    assert res.cost == pytest.approx(6.4688e-4, abs=1e-5)


def _random_stable_poly(rng, order, rmax=0.9):
    roots = []
    while len(roots) < order:
        if order - len(roots) >= 2 and rng.random() < 0.5:
            rad, ang = rng.uniform(0.1, rmax), rng.uniform(0.1, np.pi - 0.1)
            roots += [rad * np.exp(1j * ang), rad * np.exp(-1j * ang)]
        else:
            roots.append(rng.uniform(-rmax, rmax))
    return np.real(np.poly(roots))


@pytest.mark.parametrize("seed", range(6))
def test_agrees_with_pyvrft_design(seed):
    """Random stable plants, reference models and bases: our theta equals pyvrft's vrft.design.

    The plant's delay is at least M's relative degree, so y(0 … d−1) = 0 and dropping r̄ before
    time 0 (pyvrft's convention) loses nothing; where it does lose something, see
    test_recovers_ideal_controller_in_class.
    """
    vrft = pytest.importorskip("vrft")
    rng = np.random.default_rng(seed)
    ts = 1.0
    g_den = _random_stable_poly(rng, int(rng.integers(2, 4)))
    g_delay = int(rng.integers(1, g_den.size))
    g_num = rng.normal(size=g_den.size - g_delay)
    g = DiscreteTF.from_z(g_num, g_den, ts)
    m_den = _random_stable_poly(rng, int(rng.integers(1, g_delay + 1)), rmax=0.8)
    m_num = np.array([np.sum(m_den)])  # unit DC gain, relative degree = order <= plant delay
    n = 400
    u = rng.normal(size=n)
    y = g.filter(u)
    poles = rng.uniform(-0.5, 0.9, size=3)
    basis_specs = [([1.0], [1.0]), ([1.0, 0.0], [1.0, -1.0]), ([1.0], [1.0, -poles[0]]), ([1.0, 0.3], [1.0, 0.0, 0.0])]
    k = int(rng.integers(2, 5))
    basis = tuple(DiscreteTF.from_z(nu, de, ts) for nu, de in basis_specs[:k])
    c = LinearController(basis, tuple(f"t{i}" for i in range(k)))
    spec = {"num": m_num.tolist(), "den": m_den.tolist(), "ts": ts}
    ours = VRFT(spec, filter="m1m").tune(experiment(u, y, ts), c, LeastSquares(), None).theta

    td = signal.TransferFunction(m_num, m_den, dt=ts)
    one_minus = DiscreteTF.from_z(m_num, m_den, ts).one_minus()
    lf = DiscreteTF.from_z(m_num, m_den, ts) * one_minus
    l_tf = signal.TransferFunction(lf.num_z, lf.den_z, dt=ts)
    # pyvrft's SISO structure: C = [[C11]], C11 a column of basis functions (k outputs x 1 input)
    c11 = [[signal.TransferFunction(b.num_z, b.den_z, dt=ts)] for b in basis]
    theirs = vrft.design(u[:, None], y[:, None], y[:, None], td, [[c11]], l_tf).ravel()
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-7)


# -- properties ------------------------------------------------------------------------------
zeros_st = st.lists(st.floats(-0.9, 0.9), min_size=0, max_size=2)
poles_st = st.lists(st.floats(-0.85, 0.85), min_size=1, max_size=3)


@settings(max_examples=40, deadline=None)
@given(zeros=zeros_st, poles=poles_st, delay=st.integers(0, 3), seed=st.integers(0, 10_000))
def test_virtual_reference_inverts_any_model(zeros, poles, delay, seed):
    """M r̄ = y exactly, for zeros, biproper models (delay 0 with as many zeros as poles) and any delay."""
    zeros = zeros[: len(poles)]
    if delay == 0:
        zeros = (zeros + [0.1] * len(poles))[: len(poles)]
    b = np.concatenate([np.zeros(delay), np.real(np.poly(zeros)) if zeros else [1.0]])
    a = np.real(np.poly(poles))
    b = b * np.sum(a) / np.sum(b)
    m = ReferenceModel(DiscreteTF(b, a, 0.01))
    rng = np.random.default_rng(seed)
    r_true = rng.normal(size=120)
    y = m.tf.filter(r_true)
    r_bar = m.virtual_reference(y)
    d = m.tf.relative_degree
    assert r_bar.size == y.size
    tol = 1e-8 * max(1, np.abs(r_true).max())
    np.testing.assert_allclose(r_bar[d:], r_true[: y.size - d], atol=tol)  # r̄(k) = r(k), k >= 0
    np.testing.assert_allclose(r_bar[:d], 0.0, atol=tol)  # and r̄ = 0 before time 0
    np.testing.assert_allclose(m.tf.filter(r_bar), m.align(y), atol=tol)  # M r̄ = y on the grid


@settings(max_examples=30, deadline=None)
@given(m_poles=st.lists(st.floats(0.0, 0.85), min_size=1, max_size=3), m_zero=st.floats(-0.6, 0.6),
       m_delay=st.integers(1, 3), g_pole=st.floats(-0.5, 0.95), g_gain=st.floats(0.1, 2.0),
       seed=st.integers(0, 10_000))
def test_recovers_ideal_controller_in_class(m_poles, m_zero, m_delay, g_pole, g_gain, seed):
    """Noise-free data and C_d = M/(G(1-M)) in the basis: VRFT returns C_d's coefficients exactly."""
    ts = 0.01
    a_m = np.real(np.poly(m_poles))
    b_m = np.concatenate([np.zeros(m_delay), [1.0, -m_zero]])
    b_m = b_m * np.sum(a_m) / np.sum(b_m)
    m = ReferenceModel(DiscreteTF(b_m, a_m, ts))
    g = DiscreteTF([0.0, g_gain], [1.0, -g_pole], ts)
    cd = m.ideal_controller(g)
    # an unstable ideal controller has exploding regressors: outside the property
    assume(cd.poles.size == 0 or np.max(np.abs(cd.poles)) <= 1.0 + 1e-9)
    den = cd.a
    basis = tuple(DiscreteTF(np.eye(cd.b.size)[i], den, ts) for i in range(cd.b.size))
    c = LinearController(basis, tuple(f"t{i}" for i in range(len(basis))))
    u = np.random.default_rng(seed).normal(size=400)
    y = g.filter(u)
    res = VRFT(m.tf, filter="none").tune(experiment(u, y, ts), c, LeastSquares(), None)
    np.testing.assert_allclose(res.theta, cd.b, rtol=1e-6, atol=1e-6 * np.abs(cd.b).max())


def test_ls_biased_iv_unbiased_under_noise():
    """Output noise biases least squares (errors in variables); instruments from a repeat do not."""
    ts = 1.0
    g = DiscreteTF.from_z([0.5], [1.0, -0.9], ts)
    m = {"num": [0.4], "den": [1.0, -0.6], "ts": ts}
    c = pid(ts, form="velocity", terms="PI")  # C_d = 0.8 (z - 0.9)/(z - 1) = 0.08 + 0.72/(1 - z^-1) ... in class
    cd = ReferenceModel.from_config(m, ts).ideal_controller(g)
    # express C_d in the velocity PI basis [1, 1/(1 - z^-1)]: C_d = KP + KI/(1 - z^-1)
    kp, ki = -cd.b[1], cd.b[0] + cd.b[1]
    truth = np.array([kp, ki])
    rng = np.random.default_rng(1)
    u = np.repeat(rng.choice([-1.0, 1.0], size=400), 5)
    y0 = g.filter(u)
    ls, iv, arx = [], [], []
    for s in range(30):
        nr = np.random.default_rng(100 + s)
        y = y0 + 0.3 * nr.normal(size=u.size)
        y2 = y0 + 0.3 * nr.normal(size=u.size)
        exp = experiment(u, y, ts, y_iv=y2)
        exp = exp.with_(meta={"loop": "open"})
        ls.append(VRFT(m, filter="none").tune(exp, c, LeastSquares(), None).theta)
        iv.append(VRFT(m, filter="none", instrument="repeat").tune(exp, c, LeastSquares(), None).theta)
        # instruments from the same record: an ARX(1, 1) model of G identified from it
        arx.append(VRFT(m, filter="none", instrument="arx", arx_order=1).tune(exp, c, LeastSquares(), None).theta)
    ls, iv, arx = np.array(ls), np.array(iv), np.array(arx)
    se_iv = iv.std(axis=0) / np.sqrt(len(iv))
    se_ls = ls.std(axis=0) / np.sqrt(len(ls))
    assert np.all(np.abs(iv.mean(axis=0) - truth) < 4 * se_iv + 1e-3)
    se_arx = arx.std(axis=0) / np.sqrt(len(arx))
    assert np.all(np.abs(arx.mean(axis=0) - truth) < 4 * se_arx + 1e-3)
    assert np.max(np.abs(arx.mean(axis=0) - truth) / np.abs(truth)) < 0.2 * np.max(np.abs(ls.mean(axis=0) - truth)
                                                                                 / np.abs(truth))
    bias_ls = np.abs(ls.mean(axis=0) - truth)
    assert np.max(bias_ls / np.abs(truth)) > 0.2  # clearly biased
    assert np.max(bias_ls / se_ls) > 20


def test_optimal_filter_whitens_and_matches_m1m_on_white_input():
    """On white input Phi_u is flat, so L_opt = M(1-M)/sigma and theta equals the m1m solution."""
    ts = 0.01
    rng = np.random.default_rng(3)
    u = rng.normal(size=20000)
    white = ar_whitening_filter(u, 8, ts)
    np.testing.assert_allclose(white.b[1:], 0.0, atol=0.03)
    # an AR(1) input is whitened: the filtered signal's lag-1 correlation vanishes
    x = signal.lfilter([1.0], [1.0, -0.8], u)
    e = ar_whitening_filter(x, 4, ts).filter(x)
    assert abs(np.corrcoef(e[1:], e[:-1])[0, 1]) < 0.03
    g = DiscreteTF.from_z([0.1, 0.05], [1.0, -1.2, 0.4], ts)
    y = g.filter(u)
    c = pid(ts, form="backward")
    m = {"num": [1.0], "den": [0.01, 0.2, 1.0]}
    a = VRFT(m, filter="m1m").tune(experiment(u, y, ts), c, LeastSquares(), None).theta
    b = VRFT(m, filter="optimal", ar_order=8).tune(experiment(u, y, ts), c, LeastSquares(), None).theta
    np.testing.assert_allclose(b, a, rtol=0.05)


def test_unstable_inverse_refused_or_noncausal():
    ts = 0.01
    spec = {"num": [1.0, -1.5], "den": [1.0, -0.5, 0.0], "ts": ts}  # zero at 1.5, relative degree 1
    with pytest.raises(ConfigError, match=r"method.reference_model: .*outside the unit circle.*inverse=noncausal"):
        ReferenceModel.from_config(spec, ts).virtual_reference(np.ones(10))
    m = ReferenceModel.from_config({**spec, "inverse": "noncausal"}, ts)
    r = np.sin(np.arange(400) * 0.05) * np.exp(-((np.arange(400) - 200) / 60.0) ** 2)
    r_bar = m.virtual_reference(m.tf.filter(r))
    assert r_bar.size == 400 - 1 and m.delay == 1  # grid k = -1 ... 397
    np.testing.assert_allclose(r_bar[1:300], r[:299], atol=1e-9)


def test_unstable_reference_model_refused():
    with pytest.raises(ConfigError, match="not stable"):
        ReferenceModel.from_config({"num": [1.0], "den": [1.0, -1.2], "ts": 0.01}, 0.01)


def test_rank_deficient_regression_is_a_clear_error():
    ts = 0.01
    u = np.random.default_rng(0).normal(size=500)
    y = DiscreteTF.from_z([0.1], [1, -0.9], ts).filter(u)
    b = DiscreteTF.from_z([1], [1, -1], ts)
    c = LinearController((b, b), ("x", "y"))
    with pytest.raises(DataError, match="not persistently exciting.*x, y"):
        VRFT({"num": [0.2], "den": [1, -0.8], "ts": ts}).tune(experiment(u, y, ts), c, LeastSquares(), None)


def test_bounded_least_squares_respects_bounds():
    ts = 0.01
    u = np.random.default_rng(0).normal(size=800)
    y = DiscreteTF.from_z([0.1], [1, -0.9], ts).filter(u)
    c = pid(ts, form="velocity")
    free = VRFT({"num": [0.2], "den": [1, -0.8], "ts": ts}).tune(experiment(u, y, ts), c, LeastSquares(), None)
    ub = {"KP": float(free.theta[0]) / 2}
    res = VRFT({"num": [0.2], "den": [1, -0.8], "ts": ts}, bounds={"lb": [0, 0, 0], "ub": ub}).tune(
        experiment(u, y, ts), c, LeastSquares(), None)
    assert res.theta[0] <= ub["KP"] + 1e-12 and np.all(res.theta >= -1e-12)
    assert res.cost > free.cost


def test_population_optimiser_finds_the_bounded_least_squares_solution():
    """VRFT's J_V minimised by CMA-ES within bounds equals the bounded least-squares solution."""
    from methods.optim.cmaes import CMAES

    ts = 0.01
    u = np.random.default_rng(0).normal(size=800)
    y = DiscreteTF.from_z([0.1], [1, -0.9], ts).filter(u)
    c = pid(ts, form="velocity")
    m = {"num": [0.2], "den": [1, -0.8], "ts": ts}
    bounds = {"lb": [0, 0, 0], "ub": [1.0, 1.0, 1.0]}
    exact = VRFT(m, bounds=bounds).tune(experiment(u, y, ts), c, LeastSquares(), None)
    cma = VRFT(m, bounds=bounds).tune(experiment(u, y, ts), c, CMAES(seed=0), np.array([0.5, 0.5, 0.5]))
    np.testing.assert_allclose(cma.theta, exact.theta, atol=1e-5)
    assert cma.cost == pytest.approx(exact.cost, rel=1e-8)


def _g1_closed_loop(n=3000, ts=0.01):
    from pipeline.stages.loop import closed_loop
    from plants.linear import LinearPlant

    plant = LinearPlant([64.0], [1, 8, 24, 32, 16], sample_time=ts)
    r = np.ones(n)
    d = closed_loop(plant, pid(ts).tf([0.6, 0.381971, 0.23562]), r)
    return Experiment(ts=ts, t=np.arange(n) * ts, r=r, u=d.u, y=d.y)


def test_filters_that_cancel_the_inverse_accept_any_stable_reference_model():
    """A Tustin-discretised 1/(s + 1) has a zero at z = −1: M⁻¹ does not exist, but VRFT's L = M(1 − M)
    (L ē = (1 − M)² y), M-VRFT's F = M (ē = (1 − M) y) and FRIT never form it. Where the inverse
    would really be applied the error names the filter that avoids it."""
    from methods.frit import FRIT
    from methods.mvrft import ModifiedVRFT

    exp = _g1_closed_loop()
    c = pid(0.01)
    m = {"num": [1.0], "den": [1.0, 1.0], "discretisation": "tustin"}
    assert np.isclose(ReferenceModel.from_config(m, 0.01).tf.zeros, -1.0).any()
    res = VRFT(m, filter="m1m").tune(exp, c, LeastSquares())
    assert np.all(np.isfinite(res.theta)) and res.params["KP"] > 0
    with pytest.raises(ConfigError, match=r"method.reference_model: M\(z\) has zeros on the unit circle \[-1.0\].*"
                                          r"method.filter=m1m"):
        VRFT(m, filter="none").tune(exp, c, LeastSquares())
    theta0 = np.array([0.6, 0.381971, 0.23562])
    assert np.isfinite(ModifiedVRFT(m, filter="m").problem(exp, c, theta0).cost(theta0[None])[0])
    with pytest.raises(ConfigError, match=r"method.filter=m \(F = M\)"):
        ModifiedVRFT(m, filter="none").problem(exp, c, theta0)
    assert np.isfinite(FRIT(m).problem(exp, c, theta0).cost(theta0[None])[0])


def test_cancelled_inverse_equals_the_explicit_one():
    """For an invertible M, L ē computed as (1 − M)² y gives the θ of L(M⁻¹y − y) (the textbook form),
    and M-VRFT's ē with F = M is (1 − M) y."""
    from methods.mvrft import ModifiedVRFT

    exp = _g1_closed_loop()
    c = pid(0.01)
    spec = {"num": [1.0], "den": [1.0, 2.0, 1.0]}
    m = ReferenceModel.from_config(spec, 0.01)
    e_bar = m.virtual_reference(exp.y) - m.align(exp.y)
    l_filter = m.tf * m.tf.one_minus()
    phi = l_filter.filter(c.regressors(e_bar), axis=0)
    explicit = np.linalg.lstsq(phi, l_filter.filter(m.align(exp.u)), rcond=None)[0]
    np.testing.assert_allclose(VRFT(spec, filter="m1m").tune(exp, c, LeastSquares()).theta, explicit, rtol=1e-7)
    sig = ModifiedVRFT(spec, filter="m").signals(exp, c)
    y_f = m.tf.filter(exp.y)
    np.testing.assert_allclose(sig.e_bar, m.virtual_reference(y_f) - m.align(y_f), atol=1e-9)


STUDY = ["plant=g1", "controller=pi", "data=white_noise", "acquire.loop=open", "data.seed=7",
         "reference_model@method.reference_model=unit_second_order"]


@pytest.mark.slow
@pytest.mark.cli
def test_seed_study_of_least_squares_bias_and_instruments(tmp_path):
    """-m seed=0..19 of a noisy open-loop white-noise VRFT experiment (the input pinned, the noise swept):
    the LS mean is the noise-free θ moved by the errors-in-variables bias predicted from the noise's
    regressor covariance, (Φ₀ᵀΦ₀ + N R)⁻¹ Φ₀ᵀ t; both instruments' means are within 2 standard errors
    of the noise-free θ."""
    import json

    from helpers import cli
    from pipeline import config
    from pipeline.config.schema import AcquireSettings
    from pipeline.stages.acquire import acquire

    sigma = 0.02
    res = cli("pipeline", "-m", *STUDY, f"plant.noise_std={sigma}", f"seed={','.join(map(str, range(20)))}",
              "method.instrument=none,repeat,arx", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", cwd=tmp_path,
              timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    est = {"none": [], "repeat": [], "arx": []}
    for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json"):
        overrides = (p.parent / ".hydra" / "overrides.yaml").read_text()
        inst = next(k for k in est if f"method.instrument={k}" in overrides)
        est[inst].append(list(json.loads(p.read_text())["params"].values()))
    comps = config.load([*STUDY, "plant.noise_std=0"]).components
    c = comps.controller_factory(ts=0.01)
    free_exp = acquire(comps.plant, comps.source, c, None, AcquireSettings(loop="open"), comps.streams)
    free = comps.method.tune(free_exp, c, LeastSquares()).theta
    reg = comps.method.regression(free_exp, c)
    m = comps.method.reference(0.01).tf
    impulse = np.zeros(free_exp.n)
    impulse[0] = 1.0
    h = c.regressors((m.one_minus() * m.one_minus()).filter(impulse))  # the noise's path into Φ (L ē = (1 − M)² y)
    n_rows = reg.target.size
    predicted = np.linalg.solve(reg.phi.T @ reg.phi + n_rows * sigma ** 2 * h.T @ h, reg.phi.T @ reg.target)
    for inst, values in est.items():
        v = np.array(values)
        assert v.shape == (20, 2), inst
        mean, se = v.mean(axis=0), v.std(axis=0, ddof=1) / np.sqrt(len(v))
        print(inst, mean, se, (mean - free) / se)
        if inst == "none":
            assert np.max(np.abs(mean - free) / se) > 5  # clearly biased ...
            assert np.all(np.abs(mean - predicted) < 3 * se + 1e-3 * np.abs(free))  # ... by the predicted amount
        else:
            assert np.all(np.abs(mean - free) < 2 * se), inst
    print("noise-free", free, "predicted LS", predicted)

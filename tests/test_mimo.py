"""Multivariable VRFT: the plants, agreement with pyvrft, exact recovery, and diagonal against full PI."""

import numpy as np
import pytest
from scipy import signal

from methods.core.controllers import pid
from methods.core.errors import ConfigError
from methods.core.mimo import MIMOController, MIMOExperiment, TransferMatrix
from methods.core.mimo_loop import loop_figures, loop_poles, simulate_loop, step_matrix
from methods.core.transfer import DiscreteTF, FilterState
from methods.vrft_mimo import MultivariableVRFT
from plants.mimo import quadruple_tank, tank_time_constants, wood_berry


def first_order(pole: float, ts: float, delay: int = 1) -> DiscreteTF:
    """(1 − p) z^{-delay} / (1 − p z⁻¹): unit DC gain."""
    return DiscreteTF(np.concatenate([np.zeros(delay), [1 - pole]]), np.array([1.0, -pole]), ts)


def open_loop_experiment(plant, n: int, seed: int, hold: int = 5) -> MIMOExperiment:
    """Uncorrelated random steps held ``hold`` samples on each input (independent streams)."""
    streams = np.random.SeedSequence(seed).spawn(plant.n)
    u = np.column_stack([np.repeat(np.random.default_rng(s).choice([-1.0, 1.0], n // hold + 1), hold)[:n]
                         for s in streams])
    y = plant.open_loop(u, seed)
    return MIMOExperiment(plant.sample_time, r=u.copy(), u=u, y=y, meta={"loop": "open"})


# -- the plants ----------------------------------------------------------------------------------
def test_quadruple_tank_has_the_papers_time_constants_and_relative_gains():
    """Johansson (2000): T = 62, 90, 23, 30 s at P₋ and 63, 91, 39, 56 s at P₊; the steady-state
    relative gain λ₁₁ = γ₁γ₂/(γ₁ + γ₂ − 1) is 1.4 at P₋ and −0.64 at P₊ (read off the assembled G)."""
    np.testing.assert_allclose(tank_time_constants((12.4, 12.7, 1.8, 1.4)), [62, 90, 23, 30], atol=1.0)
    np.testing.assert_allclose(tank_time_constants((12.6, 13.0, 4.8, 4.9)), [63, 91, 39, 56], atol=1.0)
    for phase, rga in (("minimum", 1.4), ("nonminimum", -0.64)):
        k = quadruple_tank(phase).linear_model().dcgain()
        assert k[0, 0] * k[1, 1] / (k[0, 0] * k[1, 1] - k[0, 1] * k[1, 0]) == pytest.approx(rga, abs=0.01)
    with pytest.raises(ConfigError, match="plant.phase"):
        quadruple_tank("sideways")


def test_wood_berry_elements_have_their_delays_and_gains():
    g = wood_berry().linear_model()
    assert g.delays() == [[2, 4], [8, 4]]  # (the dead times in minutes, plus the ZOH's sample)
    np.testing.assert_allclose(g.dcgain(), [[12.8, -18.9], [6.6, -19.4]], rtol=1e-9)


def test_transfer_matrix_errors_name_the_element():
    with pytest.raises(ConfigError, match=r"plant.tf\[1\]\[0\].delay_s: 0.5 s is not a whole number of samples of 1.0 s"):
        TransferMatrix.from_config([[{"num": [1], "den": [1, 1]}, 0], [{"num": [1], "den": [1, 1], "delay_s": 0.5}, 0]],
                                   ts=1.0)
    with pytest.raises(ConfigError, match="rows of different lengths"):
        TransferMatrix.from_config([[{"num": [1], "den": [1, 1]}, 0], [0]], ts=1.0)


def test_each_output_has_its_own_noise_stream():
    plant = wood_berry(noise_std=[0.1, 0.2], seed=4)
    noise = plant.noise(5000)
    assert np.std(noise[:, 0]) == pytest.approx(0.1, rel=0.05) and np.std(noise[:, 1]) == pytest.approx(0.2, rel=0.05)
    assert abs(np.corrcoef(noise.T)[0, 1]) < 0.05
    np.testing.assert_array_equal(noise, plant.noise(5000))


# -- agreement with pyvrft -------------------------------------------------------------------------
def _pyvrft_theta(data, controller, models, filtered=True):
    vrft = pytest.importorskip("vrft")
    ts = data.ts
    sc = lambda tf: signal.TransferFunction(tf.num_z, tf.den_z, dt=ts)
    n = len(models)
    td = [[sc(models[i]) if i == j else 0 for j in range(n)] for i in range(n)]
    lf = [[sc(models[i] * models[i].one_minus()) if i == j else 0 for j in range(n)] for i in range(n)]
    if not filtered:
        lf = [[sc(DiscreteTF.gain(1.0, ts)) if i == j else 0 for j in range(n)] for i in range(n)]
    cs = [[[] if c is None else [[sc(b)] for b in c.basis] for c in row] for row in controller.elements]
    return vrft.design(data.u, data.y, data.y, td, cs, lf).ravel()


@pytest.mark.parametrize("plant_name", ["wood_berry", "quadruple_tank"])
@pytest.mark.parametrize("full", [False, True])
def test_gains_equal_pyvrft_design(plant_name, full):
    """The tool's own experiments on both plants, diagonal and full PI: θ equals pyvrft's
    vrft.design with the same M, L = M(1 − M) and basis (relative error ≤ 1e-6).

    Noise-free, the plant's delay gives y(0) = 0, so r̄ before time 0 is zero and pyvrft's
    dropping it loses nothing; with measurement noise y(0) ≠ 0 and the two differ by that one
    sample's term (a relative 1e-3 here)."""
    runs = {}
    for noise in (0.0, 1.0):
        plant = wood_berry(noise_std=0.05 * noise) if plant_name == "wood_berry" else \
            quadruple_tank(noise_std=0.01 * noise)
        ts = plant.sample_time
        data = open_loop_experiment(plant, 1500 if plant_name == "wood_berry" else 3000, seed=2,
                                    hold=5 if plant_name == "wood_berry" else 30)
        models = [first_order(0.8, ts), first_order(0.85, ts)] if plant_name == "wood_berry" else \
            [first_order(0.97, ts), first_order(0.98, ts)]
        controller = MIMOController.of(pid(ts, terms="PI"), 2, full=full)
        runs[noise] = (MultivariableVRFT(models).tune(data, controller), _pyvrft_theta(data, controller, models))
    ours, theirs = runs[0.0]
    assert ours.size == (8 if full else 4)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9 * np.abs(theirs).max())
    ours, theirs = runs[1.0]
    np.testing.assert_allclose(ours, theirs, rtol=1e-3, atol=1e-4 * np.abs(theirs).max())


# -- exact recovery --------------------------------------------------------------------------------
def test_noise_free_data_of_a_full_pi_that_matches_m_recovers_its_gains():
    """A plant built so that the loop with a full 2 × 2 PI C₀ equals M = diag(M₁, M₂) exactly
    (G = M(I − M)⁻¹C₀⁻¹): VRFT on its noise-free open-loop data returns C₀'s gains to 1e-8."""
    ts = 1.0
    c = MIMOController.of(pid(ts, terms="PI"), 2, full=True)
    theta0 = np.array([0.8, 0.3, 0.2, 0.05, -0.1, -0.04, 0.6, 0.25])
    c0 = c.matrix(theta0)
    poles = (0.7, 0.6)
    models = [first_order(p, ts) for p in poles]
    # C₀ = N/(1 − z⁻¹) element by element (a common denominator), so C₀⁻¹ = (1 − z⁻¹) adj(N)/det N and
    # G_ij = (1 − p_i) z⁻¹ adj(N)_ij / det N
    nums = [[np.polymul(el.b, [1.0]) for el in row] for row in c0.rows]
    assert all(np.allclose(el.a, [1.0, -1.0]) for row in c0.rows for el in row)
    det = np.polysub(np.polymul(nums[0][0][::-1], nums[1][1][::-1]), np.polymul(nums[0][1][::-1], nums[1][0][::-1]))[::-1]
    adj = [[nums[1][1], -nums[0][1]], [-nums[1][0], nums[0][0]]]
    rows = tuple(tuple(DiscreteTF(np.concatenate([[0.0], (1 - poles[i]) * adj[i][j]]), det, ts) for j in range(2))
                 for i in range(2))
    g = TransferMatrix(rows, ts)
    assert all(el.is_stable() for row in rows for el in row)
    rng = np.random.default_rng(0)
    u = np.repeat(rng.normal(size=(60, 2)), 10, axis=0)
    data = MIMOExperiment(ts, r=u, u=u, y=g.filter(u))
    theta = MultivariableVRFT(models).tune(data, c)
    np.testing.assert_allclose(theta, theta0, rtol=1e-8, atol=1e-10)
    # and the loop with C₀ is M: a step on r₁ gives M₁'s step on y₁ and nothing on y₂
    y = step_matrix(g, c0, 40)
    np.testing.assert_allclose(y[:, 0, 0], models[0].filter(np.ones(40)), atol=1e-9)
    np.testing.assert_allclose(y[:, 1, 0], 0.0, atol=1e-9)


# -- diagonal against full on Wood–Berry ------------------------------------------------------------
def _independent_loop(g: TransferMatrix, c: TransferMatrix, r: np.ndarray) -> np.ndarray:
    """y of the loop stepped sample by sample through each element's own filter (no state space)."""
    n = g.shape[0]
    gf = [[FilterState(el) for el in row] for row in g.rows]
    cf = [[None if el is None else FilterState(el) for el in row] for row in c.rows]
    y = np.zeros_like(r)
    x_out = [[0.0] * n for _ in range(n)]  # each plant element's output, due to its state (strictly proper)
    for k in range(r.shape[0]):
        y[k] = [sum(gf[i][j].output for j in range(n)) for i in range(n)]
        e = r[k] - y[k]
        u = [sum(cf[i][j].step(e[j]) for j in range(n) if cf[i][j] is not None) for i in range(n)]
        for i in range(n):
            for j in range(n):
                x_out[i][j] = gf[i][j].step(u[j])
    return y


def test_full_pi_beats_diagonal_pi_on_coupling_and_both_are_stable_on_wood_berry():
    plant = wood_berry(noise_std=0.02, seed=1)
    ts = plant.sample_time
    data = open_loop_experiment(plant, 2000, seed=3, hold=8)
    models = [first_order(0.85, ts, delay=2), first_order(0.85, ts, delay=4)]
    g = plant.linear_model()
    figures, loops = {}, {}
    for full in (False, True):
        c = MIMOController.of(pid(ts, terms="PI"), 2, full=full)
        loops[full] = c.matrix(MultivariableVRFT(models).tune(data, c))
        figures[full] = loop_figures(g, loops[full], 300)
        assert figures[full]["closed_loop_stable"] == 1.0 and np.max(np.abs(loop_poles(g, loops[full]))) < 1
        r = np.zeros((300, 2))
        r[:, 0] = 1.0
        y_state_space, _ = simulate_loop(g, loops[full], r)
        y_independent = _independent_loop(g, loops[full], r)
        np.testing.assert_allclose(y_state_space, y_independent, atol=1e-9)
        assert abs(y_independent[-1, 0] - 1.0) < 0.02 and abs(y_independent[-1, 1]) < 0.02  # (settled on r)
    assert figures[True]["coupling"] < 0.7 * figures[False]["coupling"], (figures[True], figures[False])
    for key in ("gain_margin_db_1", "phase_margin_deg_1", "overshoot_pct_1", "settling_time_s_2", "min_sv_i_plus_l"):
        assert key in figures[True] and np.isfinite(figures[True][key])


def test_the_docs_example_runs_and_prints_what_the_page_shows(capsys):
    """docs/methods/mimo.md's Python block, run as shown: its output is the page's text block."""
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "methods" / "mimo.md").read_text()
    code = re.search(r"```python\n(.*?)```", page, re.S).group(1)
    shown = re.search(r"```python\n.*?```\n\nprints\n\n```text\n(.*?)```", page, re.S).group(1)
    exec(compile(code, "docs/methods/mimo.md", "exec"), {})
    assert capsys.readouterr().out == shown


# -- the pipeline on a multivariable plant -----------------------------------------------------------
def test_the_pipeline_tunes_wood_berry_with_a_full_pi_and_records_every_output(run):
    """``python -m pipeline plant=wood_berry method=vrft controller=pi_full`` with the defaults: the
    summary, the MLflow run and the files show the gains of every element and the figures of every
    output; the full PI couples the loops less than the diagonal one on the same experiment."""
    import pandas as pd

    docs = {}
    for controller in ("pi_full", "pi_diagonal"):
        doc, out = run("plant=wood_berry", "method=vrft", f"controller={controller}", "plots=true")
        docs[controller] = doc
        assert doc["status"] == "ok" and doc["verdict"] == "improved", doc
        assert any("open loop" in n and "uncorrelated" in n for n in doc["notes"])
        assert any(n.startswith("method.reference_model: auto gives M1(s) = e^(-1 s)") for n in doc["notes"])
        m = doc["metrics"]
        for key in ("J", "J_1", "J_2", "coupling", "coupling_12", "coupling_21", "min_sv_i_plus_l",
                    "phase_margin_deg_1", "gain_margin_db_2", "settling_time_s_1", "overshoot_pct_2"):
            assert key in m and np.isfinite(m[key]), key
        assert m["J"] == pytest.approx(m["J_1"] + m["J_2"])
        assert m["closed_loop_stable"] == 1.0
        frame = pd.read_csv(out / "experiment.csv")
        assert list(frame.columns) == ["t", "r1", "r2", "u1", "u2", "y1", "y2"] and len(frame) == 2000
        assert abs(np.corrcoef(frame["u1"], frame["u2"])[0, 1]) < 0.1  # (the inputs' own streams)
        assert (out / "step_matrix.png").stat().st_size > 10_000 and (out / "controller.json").exists()
        logged = run.mlflow_run(doc["mlflow_run_id"]).data.metrics
        assert logged["J_1"] == pytest.approx(m["J_1"], rel=1e-5) and logged["coupling"] == pytest.approx(m["coupling"], rel=1e-5)
    assert sorted(docs["pi_full"]["params"]) == sorted(f"{k}_{i}{j}" for k in ("KP", "KI") for i in (1, 2)
                                                       for j in (1, 2))
    assert sorted(docs["pi_diagonal"]["params"]) == ["KI_11", "KI_22", "KP_11", "KP_22"]
    assert docs["pi_full"]["metrics"]["coupling"] < 0.5 * docs["pi_diagonal"]["metrics"]["coupling"]


def test_a_closed_loop_experiment_with_initial_gains_gives_j0(run):
    """Initial gains (the decentralised BLT tuning of the column, Luyben 1986: K = 0.375, −0.075 and
    τ_I = 8.29, 23.6 min) close the loop for the experiment, and J0 is the initial loop's J."""
    gains = "{KP_11: 0.375, KI_11: 0.04524, KP_22: -0.075, KI_22: -0.003178}"
    doc, _ = run("plant=wood_berry", "method=vrft", "controller=pi_diagonal", f"acquire.initial_params={gains}")
    assert doc["status"] == "ok", doc
    assert any("closed loop with the initial gains" in n for n in doc["notes"])
    assert doc["initial_params"]["KP_11"] == 0.375 and "J0" in doc["metrics"] and "J0_2" in doc["metrics"]
    assert doc["verdict"] in ("improved", "no_better")
    assert (doc["verdict"] == "improved") == (doc["metrics"]["J"] < doc["metrics"]["J0"])


@pytest.mark.parametrize("overrides,match", [
    (["plant=wood_berry", "method=frit"], "method: frit tunes single-input single-output loops; a multivariable plant"),
    (["plant=wood_berry", "method=vtiger", "data=step"], "method: vtiger tunes single-input single-output loops"),
    (["plant=wood_berry", "optimiser=pso"], "method.bounds: PSO needs finite lb and ub for every parameter"),
    (["plant=wood_berry", "method.filter=optimal"], "method.filter: a multivariable plant takes m1m or none"),
    (["plant=quadruple_tank", "controller=pi"], "controller: plant quadruple_tank (minimum phase) is 2 × 2: choose"),
    (["plant=g1", "controller=pi_full"], "controller: a multivariable controller, and plant g1 has one loop"),
    (["plant=wood_berry", "method.instrument=arx"], "method.instrument: instrument=arx is not offered for a multivariable"),
    (["plant=quadruple_tank", "plant.phase=sideways"], "plant.phase: expected one of minimum, nonminimum"),
    (["plant=wood_berry", "acquire.initial_params={KP_11: 1}"], "acquire.initial_params: expected gains"),
    (["plant=g1", "method.reference_model.tf=[[{num: [1], den: [1, 1]}]]"],
     "method.reference_model.tf: a matrix M is for a multivariable plant"),
    (["plant=wood_berry", "method.reference_model.tf=[[{num: [1], den: [10, 1]}]]"],
     "method.reference_model.tf: expected 2 × 2 for this plant, got 1 × 1"),
])
def test_multivariable_bad_input_is_one_line_naming_the_key(run, capsys, overrides, match):
    doc, _ = run(*overrides, expect_fail=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and match in err[-1], err[-1]
    assert doc["status"] == "failed" and run.mlflow_run(doc["mlflow_run_id"]).info.status == "FAILED"


def test_the_diagonal_against_full_preset_composes_four_jobs():
    from tests.helpers import compose

    cfg = compose(["experiment=mimo_pi"], return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    assert params.plant == "wood_berry,quadruple_tank" and params.controller == "pi_diagonal,pi_full"
    assert cfg.method._target_ == "methods.vrft.VRFT"


def test_a_deterministic_source_gives_one_experiment_per_input(run):
    """A square wave drives one input at a time (the other at rest), one experiment after the other."""
    import pandas as pd

    doc, out = run("plant=tf_mimo", "method=vrft", "data=square", "data.period=200", "data.duration=600")
    assert doc["status"] == "ok" and doc["verdict"] == "improved", doc
    assert any("one square experiment per input, one after another (600 samples each)" in n for n in doc["notes"])
    frame = pd.read_csv(out / "experiment.csv")
    assert len(frame) == 1200
    assert (frame["u2"][:600] == 0).all() and (frame["u1"][600:] == 0).all() and frame["u1"][:600].abs().max() > 0


def test_instruments_and_any_solver_on_the_stacked_regression():
    """``problem()`` is one regression for every solver: least squares equals ``tune()``; with a
    second experiment as instruments (``instrument=repeat``) θ equals pyvrft's design with y_iv
    (relative 1e-6; y(0) = 0 as the conventions agree there) and differs from least squares; CMA-ES
    in a box finds the least-squares optimum on the same batch cost, and a bound holds."""
    import dataclasses

    from methods.optim.cmaes import CMAES
    from methods.optim.least_squares import LeastSquares

    plant = wood_berry(noise_std=1.0)
    ts = plant.sample_time
    data = open_loop_experiment(plant, 1500, seed=2, hold=5)
    y, y_iv = data.y.copy(), plant.open_loop(data.u, seed=99)
    y[0], y_iv[0] = 0.0, 0.0  # (the first sample at rest)
    data = dataclasses.replace(data, y=y, y_iv=y_iv)
    models = [first_order(0.8, ts), first_order(0.85, ts)]
    c = MIMOController.of(pid(ts, terms="PI"), 2, full=True)
    ls = LeastSquares().solve(MultivariableVRFT(models).problem(data, c)).x
    np.testing.assert_allclose(ls, MultivariableVRFT(models).tune(data, c), rtol=1e-10)
    np.testing.assert_allclose(ls, _pyvrft_theta(data, c, models), rtol=1e-6)
    iv = LeastSquares().solve(MultivariableVRFT(models, instrument="repeat").problem(data, c)).x
    vrft = pytest.importorskip("vrft")
    sc = lambda tf: signal.TransferFunction(tf.num_z, tf.den_z, dt=ts)
    td = [[sc(models[i]) if i == j else 0 for j in range(2)] for i in range(2)]
    lf = [[sc(models[i] * models[i].one_minus()) if i == j else 0 for j in range(2)] for i in range(2)]
    cs = [[[[sc(b)] for b in el.basis] for el in row] for row in c.elements]
    np.testing.assert_allclose(iv, vrft.design(data.u, data.y, y_iv, td, cs, lf).ravel(), rtol=1e-6)
    assert np.max(np.abs(iv - ls) / np.abs(ls)) > 0.05
    box = {"lb": [-0.5] * 8, "ub": [0.5] * 8}
    found = CMAES(seed=0).solve(MultivariableVRFT(models, bounds=box).problem(data, c)).x
    np.testing.assert_allclose(found, ls, rtol=1e-3, atol=1e-6)
    held = LeastSquares().solve(MultivariableVRFT(models, bounds={"lb": {"KP_11": 0.2}}).problem(data, c)).x
    assert held[0] == pytest.approx(0.2) and ls[0] < 0.2
    with pytest.raises(ConfigError, match="method.instrument: a multivariable plant takes none or repeat"):
        MultivariableVRFT(models, instrument="arx")


def test_a_multivariable_run_s_experiment_tunes_again_as_recorded_data(run):
    """experiment.csv (t, r1, r2, u1, u2, y1, y2, 17 digits) with its sidecar, read as
    ``plant=recorded``: the same gains again; the verdict says nothing validates them; auto M and a
    missing instrument column are refused naming the key."""
    m = "method.reference_model={num: [1], den: [12, 1]}"
    doc, out = run("plant=wood_berry", "method=vrft", "controller=pi_full", m)
    assert doc["status"] == "ok"
    path = out / "experiment.csv"
    again, _ = run("plant=recorded", f"plant.path={path}", "plant.loop=open", "method=vrft", "controller=pi_full", m)
    assert again["status"] == "ok" and again["verdict"] == "suspect", again
    assert "no simulator and no prediction of a multivariable loop" in again["reasons"][0]
    for k, v in doc["params"].items():
        assert again["params"][k] == pytest.approx(v, rel=1e-9), k
    assert again["metrics"]["J_V"] == pytest.approx(doc["metrics"]["J_V"], rel=1e-9)
    for extra, match in ((["method=vrft"], "method.reference_model: auto scales M to a multivariable plant's own"),
                         (["method=vrft", m, "method.instrument=repeat"], "method.instrument=repeat needs the columns")):
        failed, _ = run("plant=recorded", f"plant.path={path}", "plant.loop=open", "controller=pi_full", *extra,
                        expect_fail=True)
        assert match in failed["error"], failed["error"]


def test_a_full_reference_model_equals_pyvrft_with_the_same_full_td():
    """M with off-diagonal elements (a coupling the loop should have) is inverted as one system: θ
    equals pyvrft's design with the same full Td, L = diag(Mᵢᵢ(1 − Mᵢᵢ)) and basis; an M whose
    inverse is unstable is refused naming method.reference_model."""
    vrft = pytest.importorskip("vrft")
    plant = quadruple_tank(noise_std=0.0)
    ts = plant.sample_time
    data = open_loop_experiment(plant, 3000, seed=2, hold=30)
    m11, m22 = first_order(0.97, ts), first_order(0.98, ts)
    m12, m21 = first_order(0.9, ts) * 0.1, first_order(0.95, ts) * -0.05
    full = TransferMatrix(((m11, m12), (m21, m22)), ts)
    c = MIMOController.of(pid(ts, terms="PI"), 2, full=True)
    ours = MultivariableVRFT(full).tune(data, c)
    sc = lambda tf: signal.TransferFunction(tf.num_z, tf.den_z, dt=ts)
    td = [[sc(m11), sc(m12)], [sc(m21), sc(m22)]]
    lf = [[sc(m11 * m11.one_minus()), 0], [0, sc(m22 * m22.one_minus())]]
    cs = [[[[sc(b)] for b in el.basis] for el in row] for row in c.elements]
    theirs = vrft.design(data.u, data.y, data.y, td, cs, lf).ravel()
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9 * np.abs(theirs).max())
    diagonal = MultivariableVRFT([m11, m22]).tune(data, c)
    assert np.max(np.abs(ours - diagonal) / np.abs(diagonal)) > 0.01  # (the coupling asked for changes θ)
    r = np.zeros((50, 2))
    r[:, 0] = 1.0
    np.testing.assert_allclose(full.inverse_filter(full.filter(r))[1:], r[:-1], atol=1e-9)  # M⁻¹ M r = r, a sample on
    bad = TransferMatrix(((m11, m11), (m11, m11 * 1.0)), ts)  # (singular: no inverse)
    with pytest.raises(ConfigError, match="method.reference_model: the leading coefficients"):
        MultivariableVRFT(bad)


def test_a_full_m_from_the_command_line(run):
    """``method.reference_model.tf``: the whole M, coupling included, is the run's target (M r)."""
    import pandas as pd

    tf = "[[{num: [1], den: [60, 1]}, 0], [{num: [0.05, 0], den: [1600, 80, 1]}, {num: [1], den: [80, 1]}]]"
    doc, out = run("plant=quadruple_tank", "method=vrft", "controller=pi_full", f"method.reference_model.tf={tf}")
    assert doc["status"] == "ok" and doc["verdict"] == "improved", doc
    assert "method.reference_model.tf: the given full 2 × 2 M" in doc["notes"]
    val = pd.read_csv(out / "validation.csv")
    m = TransferMatrix.from_config([[{"num": [1], "den": [60, 1]}, 0],
                                    [{"num": [0.05, 0], "den": [1600, 80, 1]}, {"num": [1], "den": [80, 1]}]], ts=1.0)
    np.testing.assert_allclose(val[["y_target1", "y_target2"]].to_numpy(), m.filter(val[["r1", "r2"]].to_numpy()),
                               rtol=1e-8, atol=1e-10)


def test_any_basis_per_element_from_the_command_line(run):
    """``controller=basis_full`` with a basis of a gain, an integrator and a first-order lag: three
    parameters in each of the four elements, and the gain-and-integrator basis is the PI again."""
    lag = "{num: [1], den: [5, 1]}"
    doc, _ = run("plant=wood_berry", "method=vrft", "controller=basis_full",
                 f"controller.basis=[{{num: [1], den: [1]}}, {{num: [1], den: [1, 0]}}, {lag}]",
                 "controller.names=[p, i, f]")
    assert doc["status"] == "ok", doc
    assert sorted(doc["params"]) == sorted(f"{k}_{i}{j}" for k in "pif" for i in (1, 2) for j in (1, 2))
    pi, _ = run("plant=wood_berry", "method=vrft", "controller=basis_diagonal")
    backward, _ = run("plant=wood_berry", "method=vrft", "controller=pi_diagonal")
    # (the ZOH integrator ts/(z − 1) and the backward one ts/(1 − z⁻¹) differ by a delay: both fit the loop)
    assert pi["metrics"]["closed_loop_stable"] == backward["metrics"]["closed_loop_stable"] == 1.0
    assert sorted(pi["params"]) == ["theta0_11", "theta0_22", "theta1_11", "theta1_22"]


def test_a_sweeps_table_shows_the_loops_j_and_the_coupling(run, tmp_path):
    """The sweep's table (summary.md, summary.csv) of multivariable jobs has J per loop, the
    coupling and min σ(I + L) beside the gains."""
    import pandas as pd

    from pipeline.tracking.sweep import JobOutcome, sweep_table

    jobs = []
    for k, controller in enumerate(("pi_diagonal", "pi_full")):
        doc, _ = run("plant=wood_berry", "method=vrft", f"controller={controller}")
        jobs.append(JobOutcome(f"{k}_controller={controller}", [f"controller={controller}"], doc))
    sweep_table(jobs, ["controller"], tmp_path)
    df = pd.read_csv(tmp_path / "summary.csv")
    for col in ("J_1", "J_2", "coupling", "min_sv_i_plus_l", "KP_12"):
        assert col in df.columns, col
    assert df.loc[1, "coupling"] < df.loc[0, "coupling"]

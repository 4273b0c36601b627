"""The ultrasonic motor, M-VRFT and M-VRFT-D (the M-VRFT-D paper)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers import cli, ideal_usm_case
from methods.core.analysis import stable_polynomials
from methods.core.deadzone import DeadZoneCompensator, compensate, dead_zone
from methods.core.errors import ConfigError
from methods.mvrft import ModifiedVRFTD
from methods.optim.cmaes import CMAES
from plants.usm import UltrasonicMotor, check_schedule

TS = 1e-3


@settings(max_examples=200, deadline=None)
@given(u_hat=st.floats(-1e4, 1e4, allow_nan=False), a=st.floats(0.0, 90.0))
def test_compensator_is_a_right_inverse_of_the_dead_zone(u_hat, a):
    assert dead_zone(compensate(u_hat, a), a) == pytest.approx(u_hat, abs=1e-9 * max(1.0, abs(u_hat)))
    assert DeadZoneCompensator(a)(u_hat) == pytest.approx(float(compensate(u_hat, a)))


def test_stable_polynomials_match_roots():
    rng = np.random.default_rng(1)
    for order in (1, 2, 3, 4):
        p = rng.normal(size=(3000, order + 1))
        expected = [np.all(np.abs(np.roots(r)) < 1) for r in p]
        np.testing.assert_array_equal(stable_polynomials(p), expected)


def test_plant_is_the_ideal_structure_when_ideal():
    """With ideal=True the USM is exactly y = G D_a(u) with G the ZOH of K_v/(s (T s + 1))."""
    plant, g, c, m, exp = ideal_usm_case()
    np.testing.assert_allclose(exp.y, g.filter(dead_zone(exp.u, 30.0)), atol=1e-9)


def test_mvrft_d_cost_is_minimal_at_the_true_parameters():
    plant, g, c, m, exp = ideal_usm_case()
    method = ModifiedVRFTD(m, a_bounds=[0, 90])
    cost = method.problem(exp, c, np.array([4.0, 0.1, 1.0])).cost
    truth = np.array([40.0, 0.05, 150.0, 30.0])
    j_true = cost(truth[None, :])[0]
    assert j_true < 1e-16
    rng = np.random.default_rng(0)
    others = truth * (1 + 0.05 * rng.standard_normal((200, 4)))
    assert np.all(cost(others) > 1e3 * max(j_true, 1e-20))
    res = method.tune(exp, c, CMAES(seed=0, max_iter=500), np.array([4.0, 0.1, 1.0]))
    np.testing.assert_allclose(res.theta, truth, rtol=2e-3)
    assert res.params["a"] == pytest.approx(30.0, abs=0.05)


def test_the_batched_cost_equals_eq_2_written_one_candidate_at_a_time():
    """The benchmark's reference (``pipeline.tools.naive``: eq (2) by lfilter and np.roots, one
    candidate per call, CMA-ES through cma's own loop and bounds) gives the batched cost's numbers,
    the same penalty for an unstable C⁻¹, and finds the same optimum."""
    from methods.core.problem import PENALTY
    from pipeline.tools.naive import cmaes_per_candidate, mvrft_d_cost

    plant, g, c, m, exp = ideal_usm_case()
    method = ModifiedVRFTD(m, a_bounds=[0, 90])
    problem = method.problem(exp, c, np.array([4.0, 0.1, 1.0]))
    sig, box = method.signals(exp, c), method.resolve_bounds(c)
    one = mvrft_d_cost(sig.u, sig.e_bar, c)
    rng = np.random.default_rng(1)
    xs = box.lb + (box.ub - box.lb) * rng.random((300, 4))
    xs[::3, 2] *= -1  # (a negative KD: C's zeros leave the unit circle for many of them)
    batched = problem.cost(xs)
    naive = np.array([one(x) for x in xs])
    unstable = batched >= PENALTY
    assert 10 < unstable.sum() < 290
    np.testing.assert_array_equal(naive >= PENALTY, unstable)
    np.testing.assert_allclose(naive[~unstable], batched[~unstable], rtol=1e-12)
    x, j, n_evals = cmaes_per_candidate(one, problem.x0, box.lb, box.ub)
    np.testing.assert_allclose(x, [40.0, 0.05, 150.0, 30.0], rtol=2e-3)
    assert j < 1e-12 and n_evals > 100


def test_mvrft_d_validation_runs_the_compensator(run):
    """The tuned loop is PID -> D^_a -> plant; on the ideal plant it follows M almost exactly."""
    doc, out = run("plant=usm_load", "method=mvrft_d", "plant.ideal=true", "plant.dead_zone_pos=20",
                   "plant.dead_zone_neg=20")
    assert doc["status"] == "ok", doc["error"]
    assert doc["metrics"]["a_hat"] == pytest.approx(30.0, abs=1.0)
    assert doc["metrics"]["J"] < 1.0 < 1000 < doc["metrics"]["J0"]
    ctrl = json.loads((out / "controller.json").read_text())
    assert ctrl["compensator"] == {"type": "dead_zone_inverse", "a": pytest.approx(doc["params"]["a"])}


def test_default_run_is_case1_of_the_paper(run):
    doc, out = run("plant=usm_load", "method=mvrft_d")  # the app's defaults (the runner pins g1/vrft otherwise)
    assert (doc["plant"], doc["method"], doc["data"], doc["optimiser"]) == ("usm_load", "mvrft_d", "sinusoid", "cmaes")
    assert doc["initial_params"] == {"KP": 4.0, "KI": 0.1, "KD": 1.0}
    m = doc["metrics"]
    assert m["J"] < m["J0"] / 20
    assert abs(m["a_hat"] - 30.0) <= 3.0
    assert set(doc["params"]) == {"KP", "KI", "KD", "a"}
    assert run.mlflow_run(doc["mlflow_run_id"]).data.metrics["a_hat"] == pytest.approx(m["a_hat"], rel=1e-5)


def test_load_schedule_switches_the_dead_zone():
    plant = UltrasonicMotor(load_schedule=[[0.5, 1.0]])
    assert not plant.loaded(0.2) and plant.loaded(0.7) and not plant.loaded(1.2)
    assert plant.effective_dead_zone(True) == pytest.approx(30.0)
    with pytest.raises(ConfigError, match=r"load_schedule: intervals \[0.0, 2.0\] and \[1.0, 3.0\] overlap"):
        check_schedule([[0, 2], [1, 3]])
    with pytest.raises(ConfigError, match=r"load_schedule\[0\]: times must be non-negative"):
        check_schedule([[-1, 2]])
    with pytest.raises(ConfigError, match=r"load_schedule\[0\]: t_off must be after t_on"):
        check_schedule([[2, 1]])


@pytest.mark.parametrize("overrides,match", [
    (["acquire.initial_params={KP:500,KI:0.1,KD:1}"], "lies outside the bounds"),
    (["method.a_bounds=[-1,90]"], "method.a_bounds: the dead-zone bound must be non-negative"),
    (["method.bounds={lb:[0,0,0,-5],ub:[400,4,2000,90]}"], "method.bounds.lb: the dead-zone bound must be non-negative"),
    (["method.reference_model={num:[0.1],den:[1,-1.1],ts:0.001}"], "method.reference_model: reference model M(z) is not stable"),
    (["optimiser=least_squares"], "optimiser: least_squares solves criteria linear in the parameters; mvrft_d's is not"),
    (["method.filter=m1m"], "method.filter: expected none, m or a transfer function"),
    (["plant.load_schedule=[[1,2],[1.5,3]]"], "plant.load_schedule: intervals"),
])
def test_bad_input(run, capsys, overrides, match):
    doc, _ = run("plant=usm_load", "method=mvrft_d", *overrides, expect_fail=True)
    assert match in doc["error"]
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: ")
    assert run.mlflow_run(doc["mlflow_run_id"]).info.status == "FAILED"


@pytest.mark.cli
@pytest.mark.slow  # (the default suite composes every README sweep, Table 1's included: tests/test_readme.py)
def test_short_table1_sweep_composes_and_runs(tmp_path):
    res = cli("pipeline", "-m", "experiment=table1", "case=case1,case6", "method=vrft,mvrft_d",
              cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    docs = [json.loads(p.read_text()) for p in sorted(tmp_path.glob("outputs/multirun/*/*/*/summary.json"))]
    assert len(docs) == 4 and all(d["status"] == "ok" for d in docs)
    rep = cli("pipeline.tools.report", "table1", "--sweep", "latest", cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    lines = rep.stdout.splitlines()
    assert lines[0].startswith("| J: simulated (paper) | Case 1 | Case 6 |")
    assert any(line.startswith("| M-VRFT-D |") and "(82.2)" in line and "(30.2)" in line for line in lines)


@pytest.mark.cli
@pytest.mark.slow
def test_full_table1_claims(tmp_path):
    """All 21 jobs: M-VRFT-D has the lowest J in at least 6 of 7 cases and â is within 3° of 30°."""
    res = cli("pipeline", "-m", "experiment=table1", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
              cwd=tmp_path, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    docs = [json.loads(p.read_text()) for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json")]
    assert len(docs) == 21
    by_case: dict[int, dict[str, dict]] = {}
    for p in tmp_path.glob("outputs/multirun/*/*/*/summary.json"):
        d = json.loads(p.read_text())
        overrides = (p.parent / ".hydra" / "overrides.yaml").read_text()
        case = int(overrides.split("case=case")[1][0])
        by_case.setdefault(case, {})[d["method"]] = d
    wins = sum(min(v, key=lambda m: v[m]["metrics"]["J"]) == "mvrft_d" for v in by_case.values())
    assert wins >= 6
    for case, v in by_case.items():
        assert abs(v["mvrft_d"]["metrics"]["a_hat"] - 30.0) <= 3.0, case

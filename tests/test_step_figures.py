"""Step figures against the loop's steady state (one definition: :func:`methods.core.step.step_figures`),
checked against python-control's ``step_info`` of the closed loop, which, as MATLAB's ``stepinfo``,
takes the closed loop's DC gain as the final value."""

from __future__ import annotations

import control
import numpy as np
import pytest
import yaml

from helpers import CONF
from methods.core.analysis import closed_loop_dc_gain
from methods.core.controllers import pid
from methods.core.experiment import Experiment
from methods.core.step import step_info
from methods.core.transfer import DiscreteTF, discretise
from methods.vtiger.virtual_model import StepOptions
from pipeline.stages.loop import closed_loop
from plants.linear import LinearPlant

TS = 0.01
ZN = {"KP": 0.6, "KI": 0.381971, "KD": 0.23562}  # the V-Tiger paper's eq (22), the G plants' initial PID
#: The validated figures are the subject here: no plots, no prediction, no MLflow run.
QUICK = ("plots=false", "validate.predictor=none", "tracking.enabled=false")


def plant_model(name: str) -> DiscreteTF:
    spec = yaml.safe_load((CONF / "plant" / f"{name}.yaml").read_text())
    return discretise(np.array(spec["num"], float), np.array(spec["den"], float), TS)


def independent(g: DiscreteTF, gains: dict[str, float], horizon: float) -> dict[str, float]:
    """python-control's step_info of the closed loop G C/(1 + G C), simulated by python-control."""
    c = pid(TS).tf([gains[k] for k in ("KP", "KI", "KD")])
    loop = control.feedback(control.ss(g.to_control()) * control.ss(c.to_control()), 1)
    t = np.arange(int(round(horizon / TS))) * TS
    y = control.forced_response(loop, T=t, U=np.ones_like(t)).outputs
    info = control.step_info(y, timepts=t, final_output=float(control.dcgain(loop)))
    return {"overshoot_pct": info["Overshoot"], "settling_time_s": info["SettlingTime"]}


def test_the_definition_is_python_controls_against_the_dc_gain():
    """A P loop (no integral action) settles at its DC gain T(1) = G(1)K/(1 + G(1)K), not at 1."""
    g = plant_model("g1")
    c = DiscreteTF.gain(0.3, TS)
    t = np.arange(3000) * TS
    gain = closed_loop_dc_gain(g, c)
    assert gain == pytest.approx(4 * 0.3 / (1 + 4 * 0.3), rel=1e-7)  # G1(0) = 64/16 = 4
    loop = control.feedback(control.ss(g.to_control()) * 0.3, 1)
    ref = control.forced_response(loop, T=t, U=np.ones_like(t)).outputs
    mine = step_info(t, ref, 0.0, final=gain)
    theirs = control.step_info(ref, timepts=t, final_output=float(control.dcgain(loop)))
    assert mine["settling_time_s"] == pytest.approx(theirs["SettlingTime"], abs=TS)
    assert mine["overshoot_pct"] == pytest.approx(theirs["Overshoot"], abs=1e-6)
    assert mine["rise_time_s"] == pytest.approx(theirs["RiseTime"], abs=TS)


@pytest.mark.parametrize("plant", [f"g{i}" for i in range(1, 10)])
def test_every_g_plant_settles_where_an_independent_simulation_says(run, plant):
    """The ZN PID of every G plant, evaluated as given (method=none): the reported settling time and
    overshoot equal python-control's on the same loop, the band drawn about the steady state."""
    doc, _ = run(f"plant={plant}", "method=none", "data.duration=60", *QUICK)
    truth = independent(plant_model(plant), ZN, 60.0)
    m = doc["metrics"]
    if np.isfinite(truth["settling_time_s"]):
        assert m["settling_time_s"] == pytest.approx(truth["settling_time_s"], abs=TS, rel=0.02), plant
    else:
        assert "settling_time_s" not in m
    assert m["overshoot_pct"] == pytest.approx(truth["overshoot_pct"], abs=1e-3), plant
    assert m["initial_settling_time_s"] == pytest.approx(m["settling_time_s"], abs=TS)  # (the same loop)


def test_a_creeping_loop_is_not_called_settled_early(run):
    """G4 with a small integral gain (a V-Tiger result under the old definition): the loop creeps
    towards 1 and enters its 2 % band for good at ≈ 8.5 s; a band drawn about y(100 s) said 3.1 s."""
    gains = {"KP": 0.435, "KI": 0.0111, "KD": 0.249}
    doc, _ = run("plant=g4", "method=none", "method.params={KP: 0.435, KI: 0.0111, KD: 0.249}", "data.duration=100",
                 *QUICK)
    truth = independent(plant_model("g4"), gains, 100.0)
    assert truth["settling_time_s"] > 8.0
    assert doc["metrics"]["settling_time_s"] == pytest.approx(truth["settling_time_s"], abs=TS)


def test_a_loop_not_settled_within_the_horizon_has_no_settling_time(run):
    doc, _ = run("plant=g4", "method=none", "method.params={KP: 0.435, KI: 0.0111, KD: 0.249}", "data.duration=8")
    assert "settling_time_s" not in doc["metrics"] and "overshoot_pct" in doc["metrics"]
    assert any("longer than the horizon" in n for n in doc["notes"]), doc["notes"]


def test_the_virtual_steady_state_is_the_loops_dc_gain():
    """V-Tiger measures each candidate's virtual step response against the candidate loop's steady
    state: the step for integral action, G(1)K(1)/(1 + G(1)K(1)) with G(1) from the data's steady end
    for a candidate whose zero cancels the PID's integrator (KI = 0)."""
    plant = LinearPlant([64.0], [1, 8, 24, 32, 16], sample_time=TS)
    ctl = pid(TS)
    n = 6000
    d = closed_loop(plant, ctl.tf(list(ZN.values())), np.ones(n))
    exp = Experiment(ts=TS, t=np.arange(n) * TS, r=np.ones(n), u=d.u, y=d.y)
    loop = StepOptions().prepare(exp, ctl).precise
    pd_gains, pid_gains = np.array([0.3, 0.0, 0.1]), np.array(list(ZN.values()))
    steady = loop.steady(np.vstack([pd_gains, pid_gains]))
    assert steady[0] == pytest.approx(closed_loop_dc_gain(plant.linear_model(), ctl.tf(pd_gains)), rel=1e-6)
    assert steady[1] == 1.0


def test_an_overshoot_of_rounding_size_is_zero_and_a_real_one_is_kept():
    """A response that meets its steady state to the last bits has no overshoot (not 3.5e-11 %);
    one of 1e-4 % is a figure."""
    from methods.core.step import step_figures

    t = np.arange(400) * 0.01
    smooth = 1 - np.exp(-t)
    smooth[-1] = 1 + 3.5e-13
    bump = smooth.copy()
    bump[200] = 1 + 1e-6
    figs = step_figures(t, np.vstack([smooth, bump]), final=1.0)
    assert figs["overshoot_pct"][0] == 0.0 and figs["undershoot_pct"][0] == 0.0
    assert figs["overshoot_pct"][1] == pytest.approx(1e-4, rel=1e-6)

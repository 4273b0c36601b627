"""The simulation loops of the nonlinear plants: compiled (numba) and in Python, the same numbers."""

import numpy as np
import pytest

from methods.core.controllers import pid
from methods.core.deadzone import DeadZoneCompensator
from methods.core.results import LoopController
from methods.core.transfer import DiscreteTF

pytest.importorskip("numba")


def _usm(**kw):
    from plants.usm import UltrasonicMotor

    return UltrasonicMotor(**kw)


def _dc(**kw):
    from plants.dc_motor import DCMotor

    return DCMotor(**kw)


def _square(n, ts, amplitude, period, offset=0.0):
    t = np.arange(n) * ts
    return offset + np.where((t // (period / 2)) % 2 == 0, amplitude, -amplitude)


LOOPS = {
    "USM, 1-DOF PID with the compensator, load switching": (
        lambda: _usm(load_schedule=[[1.0, 2.5]]), 1e-3, 4000,
        lambda ts: LoopController(pid(ts).tf(np.array([1.2, 9.0, 0.01])), compensator=DeadZoneCompensator(18.0)),
        lambda n, ts: _square(n, ts, 4.5, 2.0)),
    "USM, every feature of the model on, 2-DOF": (
        lambda: _usm(load=True, noise_std=0.05, encoder_resolution=0.01, input_delay=3, resonance_hz=40,
                     input_quantum=0.1, stiction=0.2, stick_speed=1.0, speed_ripple=0.05), 1e-3, 4000,
        lambda ts: LoopController(DiscreteTF.gain(2.0, ts), reference=pid(ts).tf(np.array([2.0, 5.0, 0.0])),
                                  compensator=DeadZoneCompensator(30.0)),
        lambda n, ts: _square(n, ts, 4.5, 2.0)),
    "USM, the ideal structure (no coupling, no delay), 1-DOF": (
        lambda: _usm(ideal=True), 1e-3, 3000, lambda ts: LoopController(pid(ts).tf(np.array([3.0, 20.0, 0.0]))),
        lambda n, ts: _square(n, ts, 4.5, 2.0)),
    "USM, open loop": (lambda: _usm(noise_std=0.05, input_delay=2), 1e-3, 3000, lambda ts: None,
                       lambda n, ts: _square(n, ts, 40.0, 0.5)),
    "DC motor, noise, ADC, PWM steps and delay, PID": (
        lambda: _dc(seed=3), 0.01, 1500, lambda ts: LoopController(pid(ts).tf(np.array([0.3, 2.0, 0.005]))),
        lambda n, ts: _square(n, ts, 5.0, 4.0, offset=25.0)),
    "DC motor, no quantisation, no delay, open loop": (
        lambda: _dc(input_bits=0, adc_bits=0, input_delay=0), 0.01, 800, lambda ts: None,
        lambda n, ts: _square(n, ts, 1.0, 2.0, offset=1.5)),
    "DC motor, a loop that diverges": (
        lambda: _dc(input_limits=(-1e200, 1e200), input_bits=0, adc_range_rpm=1e300, adc_bits=0, noise_std_rpm=0.0),
        0.01, 3000, lambda ts: LoopController(DiscreteTF.gain(-50.0, ts)), lambda n, ts: np.full(n, -20.0)),
}


@pytest.mark.parametrize("case", list(LOOPS))
def test_the_compiled_loop_equals_the_python_loop(case, monkeypatch):
    """u, y and the true output of closed_loop / open_loop on the USM and the DC motor equal the Python
    loop's to the last bit, with each plant's features on, 1-DOF, 2-DOF, the compensator, open loop and
    a divergence (NaN from the sample after it); DDTUNE_COMPILED=0 switches the kernels off."""
    from pipeline.stages import compiled
    from pipeline.stages.loop import closed_loop, open_loop

    make, ts, n, controller, reference = LOOPS[case]
    plant = make()
    r = reference(n, ts)
    runs = {}
    for value in ("auto", "0"):
        monkeypatch.setenv(compiled.ENV, value)
        lc = controller(ts)
        runs[value] = open_loop(plant, r, 5) if lc is None else closed_loop(plant, lc, r, 5)
        assert (compiled.loop_compiled(plant, lc, r, 5) is not None) == (value == "auto")
    fast, slow = runs["auto"], runs["0"]
    for name in ("u", "y", "y_true"):
        a, b = getattr(fast, name), getattr(slow, name)
        if b is None:
            assert a is None
            continue
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert np.nanmax(slow.y) - np.nanmin(slow.y) > 0.5  # (the plant moved)
    if "diverges" in case:
        assert np.isnan(slow.y[-1]) and np.isfinite(slow.y[:10]).all()

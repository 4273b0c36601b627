"""plant=fmu: the project's own FMUs (built from C sources with FMPy's tools) stepped through FMPy."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from helpers import cli


@pytest.fixture(scope="module")
def fmus():
    from plants.fmus import example

    return {**{name: example(name) for name in ("dc_motor", "tank")}, "dc_motor3": example("dc_motor", 3)}


def test_the_fmus_pass_fmpys_validation_and_declare_their_units(fmus):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for path in fmus.values():
        assert validate_fmu(str(path)) == []
    md = read_model_description(str(fmus["dc_motor"]))
    units = {v.name: (v.causality, v.unit) for v in md.modelVariables}
    assert units["u"] == ("input", "V") and units["speed"] == ("output", "rpm") and units["angle"] == ("output", "deg")
    assert md.coSimulation.modelIdentifier == "dc_motor"
    md3 = read_model_description(str(fmus["dc_motor3"]))
    assert md3.fmiVersion == "3.0" and md3.guid == md.guid  # (the same model: its instantiation token is the GUID)
    assert {v.name: (v.type, v.unit) for v in md3.modelVariables}["speed"] == ("Float64", "rpm")


def test_the_fmu_motor_is_the_built_in_motor_to_its_integration_error(fmus):
    """The FMU integrates the motor's ODE by RK4; DCMotor samples it exactly (ZOH): equal to 1e-6
    rpm without noise and quantisation, and bit for bit through the 12-bit ADC."""
    from plants.dc_motor import DCMotor
    from plants.fmu import FMUPlant

    u = np.r_[np.zeros(5), np.full(150, 2.0), np.full(150, 3.5), np.zeros(100)]
    exact = DCMotor(noise_std_rpm=0, adc_bits=0, input_bits=0).simulate_open_loop(u)[1]
    fmu = FMUPlant(str(fmus["dc_motor"]), "u", "speed", 0.01, input_limits=[0, 5], input_delay=1)
    assert np.max(np.abs(fmu.simulate_open_loop(u)[1] - exact)) < 1e-6
    assert exact[300] == pytest.approx((3.5 - 0.4) * 25, rel=0.02)  # (steady state beyond the friction)
    adc = DCMotor(noise_std_rpm=0).simulate_open_loop(u)[1]
    fmu_adc = FMUPlant(str(fmus["dc_motor"]), "u", "speed", 0.01, input_limits=[0, 5], input_bits=8, input_delay=1,
                       output_range=[0, 100], output_bits=12)
    np.testing.assert_array_equal(fmu_adc.simulate_open_loop(u)[1], adc)
    fmi3 = FMUPlant(str(fmus["dc_motor3"]), "u", "speed", 0.01, input_limits=[0, 5], input_bits=8, input_delay=1,
                    output_range=[0, 100], output_bits=12)
    np.testing.assert_array_equal(fmi3.simulate_open_loop(u)[1], adc)  # (FMI 3.0: the same core, the same numbers)


def test_parameters_and_start_values_reach_the_fmu(fmus):
    """plant.parameters and plant.start_values are set before initialisation: 0.3 V moves the motor
    only without its 0.4 V friction, and the tank starts at its level_start."""
    from plants.fmu import FMUPlant

    u = np.full(200, 0.3)
    stuck = FMUPlant(str(fmus["dc_motor"]), "u", "speed", 0.01).simulate_open_loop(u)[1]
    free = FMUPlant(str(fmus["dc_motor"]), "u", "speed", 0.01, parameters={"friction_v": 0.0}).simulate_open_loop(u)[1]
    assert np.max(np.abs(stuck)) == 0.0 and free[-1] == pytest.approx(0.3 * 25, rel=0.05)
    tank = FMUPlant(str(fmus["tank"]), "u", "level", 0.2, parameters={"level_start": 12.0})
    assert tank.simulate_open_loop(np.zeros(1))[1][0] == pytest.approx(12.0)
    held = FMUPlant(str(fmus["tank"]), "u", "level", 0.2, start_values={"u": 50.0})
    assert held.true_output() == 0.0  # (an input's start value: its value until the first sample applies one)


def test_vtiger_and_vrft_tune_the_fmu_motor_as_the_built_in_preset(run):
    """The DC motor preset of the V-Tiger paper (noise, PWM, ADC, 50 averaged runs): the FMU gives
    the built-in motor's gains within 1 %, with V-Tiger and with VRFT."""
    vrft = ["method=vrft", "data.offset=20", "data.amplitude=10", "data.start=1", "data.duration=6",
            "acquire.warmup_s=5", "acquire.repeats=50", "method.prefilter=[average_repeats,remove_offset]",
            "method.reference_model={num:[1],den:[0.0021706,0.09318,1]}", "validate.repeats=2"]
    for chosen in (["experiment=vtiger_dc_motor", "method=vtiger", "validate.repeats=2"], vrft):
        built_in, _ = run("plant=dc_motor", *chosen)
        fmu, out = run("plant=fmu_dc_motor", *chosen)
        assert built_in["status"] == fmu["status"] == "ok", (built_in["error"], fmu["error"])
        for k, v in built_in["params"].items():
            assert fmu["params"][k] == pytest.approx(v, rel=0.01), (chosen, k)
        assert fmu["plant"] == "fmu_dc_motor"
    assert "y_true" in open(out / "validation.csv").readline()  # (the FMU's output before the sensor)


def test_mvrft_d_runs_on_the_fmu_servo_and_finds_a_dead_zone(run):
    """A nonlinear FMU (the motor's angle through its 0.4 V friction band): M-VRFT-D lowers J and
    estimates a dead zone, and beats M-VRFT, which has no compensator."""
    d, _ = run("experiment=mvrft_d_fmu_servo", "plant=fmu_servo", "method=mvrft_d")
    m, _ = run("experiment=mvrft_d_fmu_servo", "plant=fmu_servo", "method=mvrft", "~method.a0", "~method.a_bounds")
    assert d["status"] == m["status"] == "ok", (d["error"], m["error"])
    assert d["verdict"] == "improved" and d["metrics"]["J"] < 0.5 * d["metrics"]["J0"]
    assert 0.1 < d["params"]["a"] < 0.6  # V: the friction is 0.4 V
    assert d["metrics"]["J"] < m["metrics"]["J"]
    d3, _ = run("experiment=mvrft_d_fmu_servo", "plant=fmu_servo", "method=mvrft_d", "plant.path=example:dc_motor:fmi3")
    assert d3["params"] == d["params"]  # (the FMI 3.0 build of the same FMU)


BAD = {
    "no file": (["plant=fmu", "plant.path=missing.fmu", "plant.input=u", "plant.output=y", "plant.sample_time=0.01"],
                "plant.path: missing.fmu does not exist"),
    "unknown model": (["plant=fmu_dc_motor", "plant.path=example:pump"], "plant.path: 'pump' is not one of the project's FMUs"),
    "misspelt output": (["plant=fmu_dc_motor", "plant.output=sped"], "plant.output: 'sped' is not a variable of"),
    "input is an output": (["plant=fmu_dc_motor", "plant.input=speed"], "plant.input: 'speed' of"),
    "wrong unit": (["plant=fmu_dc_motor", "plant.output_unit=rad/s"], "plant.output_unit: the FMU declares speed in 'rpm'"),
    "unknown parameter": (["plant=fmu_dc_motor", "plant.parameters={gian: 20}"], "plant.parameters.gian: 'gian' is not a variable"),
    "bits without a range": (["plant=fmu_dc_motor", "plant.output_range=null"], "plant.output_bits: a resolution in bits needs"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_fmu_configs_are_one_line_naming_the_key(run, case):
    overrides, message = BAD[case]
    doc, _ = run(*overrides, "method=vrft", expect_fail=True)
    assert doc["status"] == "failed" and doc["error"].startswith(message), doc["error"]
    assert "\n" not in doc["error"]


def test_a_file_that_is_not_an_fmu_is_named(run, tmp_path):
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("readme.txt", "not an FMU")
    doc, _ = run("plant=fmu_dc_motor", f"plant.path={bad}", expect_fail=True)
    assert doc["error"].startswith(f"plant.path: {bad} is not an FMU FMPy can read"), doc["error"]


@pytest.mark.cli
def test_the_build_command_writes_an_fmu(tmp_path):
    res = cli("plants.fmus", "build", "tank", "--out", str(tmp_path / "tank.fmu"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"wrote {tmp_path / 'tank.fmu'}"
    with zipfile.ZipFile(tmp_path / "tank.fmu") as zf:
        names = set(zf.namelist())
    assert {"modelDescription.xml", "sources/tank.c", "sources/model.h"} <= names
    assert any(n.startswith("binaries/") and n.endswith(".so") for n in names)


def test_a_dead_zone_searched_without_a_gain_box_is_refused(run):
    """Without controller.bounds the dead zone was searched unbounded, method.a_bounds left out
    (the tank's a reached -301): now one line says what to give."""
    doc, _ = run("plant=fmu_tank", "method=mvrft_d", "controller=pi", "method.a0=5", expect_fail=True)
    assert doc["error"].startswith("method.a_bounds: mvrft_d searches the dead zone a within method.a_bounds"), \
        doc["error"]

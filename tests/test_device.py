"""plant=device against the emulator (plants.emulate): sessions that give the simulator's gains,
the online tuner in the device's loop, and every fault ending with the safe input and every sample
kept.

The suite's other workers load the machine, so these tests do not judge timing (a deadline, the
watchdog's period): they relax it (``TOLERANT``) and check what happens and in which order. The
timing on a quiet machine (deadline misses at 100 Hz, the time from a fault to the safe input) is
``ddtune-bench --only device``'s.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from forked import Forked
from helpers import wait_for

#: One xdist worker runs this module's sessions one after another (as the largest group, from the
#: start): they wait in real time, and spread over every worker they would leave the cores idle.
pytestmark = pytest.mark.xdist_group("device")

TS = 0.01  # 100 Hz
#: A short VRFT session on the DC motor at its operating point (20 -> 30 rpm), on the emulator and on the simulator.
VRFT = ["method=vrft", "controller=pid_dc_motor", "data=step", "data.offset=20", "data.amplitude=10", "data.start=0.5",
        "data.duration=2", "acquire.warmup_s=1", "method.prefilter=[remove_offset]",
        "method.reference_model={num:[1],den:[0.0021706,0.09318,1]}"]


@contextmanager
def emulator(plant, log=None, **faults):
    """The line-protocol emulator of ``plant`` on a free port of 127.0.0.1, in a thread (``log``:
    the CSV of every request it receives, on its own clock)."""
    from plants.emulate import Faults, LineServer

    server = LineServer(plant, faults=Faults(**faults), log=log)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        thread.join(5)


def requests_of(path):
    with open(path) as f:
        return list(csv.DictReader(f))


#: Timing relaxed for a loaded machine: no deadline fails a run, and a reply may take 2 s.
TOLERANT = ["plant.max_deadline_misses=1", "plant.max_late_in_row=1000000", "plant.watchdog_s=2"]


def device(url: str, *extra: str) -> list[str]:
    return ["plant=device", f"plant.url={url}", f"plant.sample_time={TS}", "plant.input_limits=[0,5]", *TOLERANT,
            *extra]


def motor(**kw):
    from plants.dc_motor import DCMotor

    return DCMotor(noise_std_rpm=0.0, **kw)


def log_rows(out):
    with open(out / "device.csv") as f:
        return list(csv.DictReader(f))


def test_a_vrft_session_gives_the_simulators_gains_in_real_time(run):
    """Lock step: the emulated motor sees the inputs the simulator's loop computes, so the session's
    gains and J are the simulator's; the pacer holds the loop to real time, and every sample is in
    the session log."""
    sim, _ = run("plant=dc_motor", "plant.noise_std_rpm=0", *VRFT)
    with emulator(motor()) as server:
        t0 = time.perf_counter()
        doc, out = run(*device(server.url), *VRFT)
        wall = time.perf_counter() - t0
    assert doc["status"] == "ok", doc["error"]
    assert doc["params"] == pytest.approx(sim["params"], rel=1e-9)
    assert doc["metrics"]["J"] == pytest.approx(sim["metrics"]["J"], rel=1e-9)
    m = doc["metrics"]
    assert m["device_samples"] == 2 * 300  # (acquire and validation, each 1 s of warm-up + 2 s)
    assert 0.0 <= m["deadline_miss_pct"] <= 100.0
    assert wall > 2 * 3.0  # (paced: two runs of 3 s take at least 6 s)
    rows = [r for r in log_rows(out) if not r["event"] or r["event"] == "late"]
    assert len(rows) == m["device_samples"]
    assert any("prediction is not checked" in n for n in doc["notes"])  # (no extra experiments on a rig)


#: OPC UA as the emulator serves it (the applied node: the PWM's resolution, which the simulator records too).
OPCUA = ["plant.transport=opcua", "plant.input_node='ns=2;s=u'", "plant.output_node='ns=2;s=y'",
         "plant.applied_node='ns=2;s=u_applied'"]


@pytest.mark.cli
def test_vtiger_on_the_serial_and_opc_ua_emulators_gives_the_simulators_gains(run):
    """The V-Tiger DC-motor session (one run) on both transports; VRFT's on both is the documented
    session (docs/devices.md, run by the test below)."""
    from helpers import free_port

    args = ["experiment=vtiger_dc_motor", "method=vtiger", "acquire.repeats=1", "validate.repeats=1",
            "acquire.warmup_s=1", "data.start=0.5", "data.duration=3.5", "method.prefilter=[remove_offset]",
            "~method.max_frf_error"]  # (a record of 3.5 s in place of the paper's 6: two runs of 4.5 s per transport)
    sim, _ = run("plant=dc_motor", "plant.noise_std_rpm=0", *args)
    with emulator(motor()) as server:
        serial, _ = run(*device(server.url, "controller=pid_dc_motor"), *args)
    with emulator_process(serve=("--opcua", f"opc.tcp://127.0.0.1:{free_port()}/")) as url:
        opcua, _ = run(*device(url, "controller=pid_dc_motor"), *OPCUA, *args)
    for doc in (serial, opcua):
        assert doc["status"] == "ok", doc["error"]
        assert doc["params"] == pytest.approx(sim["params"], rel=1e-9)


def test_frit_rls_tunes_online_in_real_time_on_the_emulated_motor(run):
    """The online tuner in the device's loop at 100 Hz, paced in real time: the simulator's gains
    (the USM at 10 ms, noise off)."""
    from plants.usm import UltrasonicMotor

    args = ["experiment=frit_rls_1dof", "method=frit_rls", "data=square", "controller=pid_filtered", "data.duration=3"]
    sim, _ = run("plant=usm", "plant.sample_time=0.01", "plant.noise_std=0", "plant.load_schedule=null", *args)
    with emulator(UltrasonicMotor(sample_time=0.01, noise_std=0.0)) as server:
        doc, _ = run("plant=device", "~plant.load_schedule", f"plant.url={server.url}", "plant.sample_time=0.01",
                     "plant.input_limits=[-100,100]", *TOLERANT, *args)
    assert doc["status"] == "ok", doc["error"]
    assert doc["metrics"]["realtime_factor"] <= 1.0 + 1e-3  # (paced: never faster than real time)
    assert doc["params"] == pytest.approx(sim["params"], rel=1e-9)


@contextmanager
def emulator_process(*args: str, log=None, serve=("--serial", "socket://127.0.0.1:0")):
    """``ddtune-emulate plant=dc_motor … --serial socket://127.0.0.1:0`` as a user starts it:
    its URL (the emulator's own process, forked from the warm interpreter: its log's times are not
    delayed by the test's threads)."""
    emu = Forked(None, "plant=dc_motor", "plant.noise_std_rpm=0", *serve, *args, *(["--log", str(log)] if log else []),
                 script="ddtune-emulate", cwd=Path.cwd(), env=dict(os.environ), stdout=subprocess.PIPE)
    try:
        line = emu.stdout.readline()
        assert line.startswith(f"serving dc_motor on {serve[1].split(':')[0]}"), line
        yield line.split()[-1]
    finally:
        emu.terminate()
        emu.wait(30)


@pytest.mark.cli
@pytest.mark.parametrize("fault,faults,key", [
    ("stops answering", {"stop_after": 150}, "plant.watchdog_s"),
    ("drops a burst of replies", {"burst_after": 120, "burst": 4}, "plant.watchdog_s"),
])
def test_a_device_that_does_not_answer_gets_the_safe_input_and_keeps_every_sample(run, tmp_path, fault, faults, key):
    """The watchdog fires on the first unanswered request; the safe input is the device's next
    request, sent once the watchdog's time is up; every complete sample is in experiment.csv and
    the session log."""
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in faults.items()]
    with emulator_process(*flags, log=tmp_path / "requests.csv") as url:
        doc, out = run(*device(url, "plant.watchdog_s=0.3"), *VRFT, expect_fail=True)
    assert doc["status"] == "failed" and doc["error"].startswith(f"{key}: "), doc["error"]
    assert "did not answer" in doc["error"] and "within 300 ms" in doc["error"]
    assert doc["error"].endswith("the input went to the safe value 0")
    assert run.mlflow_run(doc["mlflow_run_id"]).info.status == "FAILED"
    requests = requests_of(tmp_path / "requests.csv")
    inputs = [i for i, r in enumerate(requests) if r["command"] == "U"]
    unanswered = inputs[faults.get("stop_after", faults.get("burst_after")) - 1] + (1 if "stop_after" in faults else 0)
    safe = requests[unanswered + 1]
    assert safe["command"] == "U" and float(safe["value"]) == 0.0
    # It waited for the watchdog: 0.3 s from the unanswered request's sending, which the emulator's
    # clock stamps on receipt, a few ms later on a loaded machine (so 0.25 s, still 25 samples).
    assert float(safe["t_s"]) - float(requests[unanswered]["t_s"]) >= 0.25
    rows = log_rows(out)
    samples = [r for r in rows if r["y"] and r["u"] and not r["event"].startswith("safe")]
    kept = np.loadtxt(out / "experiment.csv", delimiter=",", skiprows=1)
    assert kept.shape[0] == len(samples) >= faults.get("stop_after", faults.get("burst_after")) - 2
    np.testing.assert_allclose(kept[:, 3], [float(r["y"]) for r in samples])


def test_an_output_beyond_its_limit_aborts_within_a_sample(run):
    with emulator(motor()) as server:
        doc, out = run(*device(server.url, "plant.output_limits=[0,25]"), *VRFT, expect_fail=True)
    assert doc["status"] == "failed"
    assert doc["error"].startswith("plant.output_limits: y = 2"), doc["error"]
    assert "is outside [0.0, 25.0]; the input went to the safe value 0" in doc["error"]
    rows = log_rows(out)
    abort = next(i for i, r in enumerate(rows) if r["event"].startswith("abort: y = "))
    assert rows[abort - 1]["event"].startswith("safe input (y = ") and float(rows[abort - 1]["u"]) == 0.0
    assert float(rows[abort - 2]["y"]) <= 25.0  # (the sample before: within the limits, applied)


BAD = {
    "no input limits": (["plant.input_limits=null"], "plant.input_limits: a device needs its input limits"),
    "safe input outside": (["plant.safe_input=9"], "plant.safe_input: 9.0 is outside input_limits [0.0, 5.0]"),
    "nobody there": (["plant.url=socket://127.0.0.1:9"], "plant.url: cannot open socket://127.0.0.1:9"),
    "other sample time": (["plant.sample_time=0.02"], "plant.sample_time: the device dc_motor at"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_device_configs_are_one_line_naming_the_key(run, case):
    extra, message = BAD[case]
    with emulator(motor()) as server:
        doc, _ = run(*device(server.url), *extra, *VRFT, expect_fail=True)
    assert doc["status"] == "failed" and doc["error"].startswith(message), doc["error"]


def test_input_and_rate_limits_hold_on_every_sample(run):
    """The controller asks for up to 31 V; the device gets at most 5 V, and never more than
    rate_limit × T of change in a sample (the emulated PWM's 8 bits on top)."""
    with emulator(motor()) as server:
        doc, out = run(*device(server.url, "plant.rate_limit=20"), *VRFT)
    assert doc["status"] == "ok", doc["error"]
    rows = [r for r in log_rows(out) if r["y"] and not r["event"].startswith("safe")]
    asked = np.array([float(r["u"]) for r in rows])
    applied = np.array([float(r["u_applied"]) for r in rows])
    assert asked.max() > 5.0 and applied.min() >= 0.0 and applied.max() <= 5.0
    run_starts = [i for i, r in enumerate(rows) if r["k"] == "0"]
    steps = np.abs(np.diff(applied))
    steps[[i - 1 for i in run_starts if i]] = 0.0  # (a new run starts from the safe input)
    assert steps.max() <= 20 * TS + 5 / 255 + 1e-9


def test_a_loop_that_cannot_keep_up_is_aborted_and_one_that_misses_deadlines_fails(run):
    """Replies 12 ms late at 100 Hz: every sample misses its deadline. Ten in a row abort the run;
    with that check off, the run's share of misses fails it at its end."""
    fast = ["data.start=0.1", "data.duration=0.5", "acquire.warmup_s=0", "plant.watchdog_s=1"]
    with emulator(motor(), latency_ms=12) as server:
        doc, out = run(*device(server.url, "plant.max_late_in_row=10", "plant.max_deadline_misses=0.01"), *VRFT,
                       *fast, expect_fail=True)
        assert doc["error"].startswith("plant.max_late_in_row: 10 samples in a row missed their deadline"), doc["error"]
        doc, out = run(*device(server.url, "plant.max_deadline_misses=0.01"), *VRFT, *fast, expect_fail=True)
    assert doc["error"].startswith("plant.max_deadline_misses: 50 of 50 samples (100 %) missed their deadline"), \
        doc["error"]
    assert np.loadtxt(out / "stopped_run.csv" if (out / "stopped_run.csv").exists() else out / "experiment.csv",
                      delimiter=",", skiprows=1).shape[0] == 50  # (the whole run kept)


def test_a_prefilter_the_data_cannot_take_is_refused_before_the_experiment(run):
    """On a rig the experiment is not run for nothing: the step that needs repeats is refused first."""
    with emulator(motor()) as server:
        doc, _ = run(*device(server.url), *VRFT, "method.prefilter=[average_repeats]", expect_fail=True)
        assert server.requests == 0
    assert doc["error"] == "method.prefilter[0]: average_repeats needs a repeated experiment (acquire.repeats > 1)"


def test_a_dry_run_prints_the_plan_and_touches_nothing(run, capsys):
    with emulator(motor()) as server:
        doc, out = run(*device(server.url, "plant.rate_limit=20"), *VRFT, "acquire.dry_run=true")
        assert server.requests == 0
    text = capsys.readouterr().out
    for line in ("dry run: nothing was sent to the plant", "3 s on the plant (300 samples at 0.01 s)",
                 "input limits [0.0, 5.0]", "rate limit 20", "safe input 0"):
        assert line in text, text
    assert doc["status"] == "dry_run" and not (out / "device.csv").exists()


@pytest.mark.cli
def test_ctrl_c_sends_the_safe_input_and_the_run_is_killed_not_running(tmp_path, store):
    """The emulator and the pipeline as a user starts them; SIGINT during the experiment. The job
    starts with SIGINT ignored, as a script's background job (``cmd &``) does: it still stops."""
    from mlflow.tracking import MlflowClient

    from helpers import store_uri

    log = tmp_path / "requests.csv"
    with emulator_process(log=log) as url:
        job = Forked("pipeline", *device(url), *VRFT, "data.duration=30", f"tracking.root={store}", "hydra.run.dir=run",
                     cwd=tmp_path, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                     sigint_ignored=True)
        assert wait_for(lambda: log.exists() and sum(1 for _ in open(log)) > 300, 60, 0.05)
        sent = time.time()
        job.send_signal(signal.SIGINT)
        out, err = job.communicate(timeout=60)
        assert job.returncode == 130, err[-2000:]
    requests = requests_of(log)
    last = [r for r in requests if r["command"] == "U"][-1]
    assert float(last["value"]) == 0.0 and float(last["t_s"]) >= sent  # (the last input: the safe one, after SIGINT)
    rows = log_rows(tmp_path / "run")
    samples = [r for r in rows if r["y"] and not r["event"].startswith("safe")]
    kept = np.loadtxt(tmp_path / "run" / "experiment.csv", delimiter=",", skiprows=1)
    assert kept.shape[0] == len(samples) > 100
    import json

    doc = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert doc["status"] == "killed"
    assert MlflowClient(store_uri(store)).get_run(doc["mlflow_run_id"]).info.status == "KILLED"


@pytest.mark.cli
def test_an_opc_ua_server_that_stops_answering_gets_the_safe_input(run, tmp_path):
    """OPC UA (asyncua): a server that stops answering writes trips the watchdog."""
    from helpers import free_port

    log = tmp_path / "requests.csv"
    with emulator_process("--stop-after=100", log=log, serve=("--opcua", f"opc.tcp://127.0.0.1:{free_port()}/")) as url:
        doc, out = run(*device(url), *OPCUA, "plant.watchdog_s=0.3", *VRFT, expect_fail=True)
    assert doc["error"].startswith("plant.watchdog_s: opc.tcp://127.0.0.1:") and "did not answer a write" in doc["error"]
    assert np.loadtxt(out / "experiment.csv", delimiter=",", skiprows=1).shape[0] >= 98
    rows = log_rows(out)  # (the server is stuck in the write it did not answer: the safe input was sent, not taken)
    abort = next(i for i, r in enumerate(rows) if r["event"].startswith("abort"))
    assert rows[abort - 1]["event"].startswith("safe input not acknowledged") and float(rows[abort - 1]["u"]) == 0.0
    assert len([r for r in requests_of(log) if r["command"] == "U"]) == 101  # (100 answered, the 101st hangs)


@pytest.mark.cli
def test_the_documented_sessions_run_against_the_emulators_the_document_starts(store, tmp_path, capsys):
    """docs/devices.md as a user follows it: each emulator it starts in the background, then each
    session (and the dry run) as written, printing what the page shows."""
    import re
    import shlex

    from test_readme import DEVICE, _overrides, assert_shown

    from helpers import ROOT, Runner

    page = (ROOT / "docs" / "devices.md").read_text()
    emulators = [shlex.split(line.rstrip(" &")) for block in re.findall(r"```bash\n(.*?)```", page, re.S)
                 for line in block.splitlines() if line.startswith("ddtune-emulate ")]
    assert len(emulators) >= 3 and all(line[-1] != "&" for line in emulators)
    procs = []
    try:
        for argv in emulators:
            proc = Forked(None, *argv[1:], script=argv[0], cwd=Path.cwd(), env=dict(os.environ), stdout=subprocess.PIPE)
            procs.append(proc)
            assert proc.stdout.readline().startswith("serving "), argv
        sessions = [c for c in DEVICE if any(f"plant.url={u}" in " ".join(c) for u in ("socket://127.0.0.1:5555",
                                                                                     "socket://127.0.0.1:5556",
                                                                                     "opc.tcp://127.0.0.1:4840/"))]
        assert len(sessions) == len(DEVICE) >= 4
        run = Runner(store, tmp_path, pin=False)
        for command in sessions:
            capsys.readouterr()
            dry = "acquire.dry_run=true" in command  # (the suite's load is not a rig's: a session's timing relaxed)
            doc, _ = run(*_overrides(command), *([] if dry else TOLERANT))
            assert doc["status"] == ("dry_run" if dry else "ok"), doc["error"]
            assert_shown(command, capsys.readouterr().out)
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(30)


@pytest.mark.parametrize("argv,message", [
    (["plant=dc_moto", "--serial", "socket://127.0.0.1:0"], "error: plant=dc_moto: no such option of plant (did you "
                                                            "mean plant=dc_motor?)"),
    (["plant=dc_motor", "plant.nosie_std=1", "--serial", "socket://127.0.0.1:0"],
     "error: plant.nosie_std: not a key of plant: did you mean plant.noise_std?"),
    (["plant=device", "plant.url=socket://127.0.0.1:9", "--serial", "socket://127.0.0.1:0"],
     "error: plant: DevicePlant is not a simulated plant to emulate"),
    (["plant=dc_motor", "--serial", "tcp://127.0.0.1:5555"], "error: --serial: tcp://127.0.0.1:5555 is not socket://HOST:PORT"),
])
def test_the_emulator_refuses_bad_input_in_one_line(capsys, argv, message):
    from pipeline.tools.emulate import main

    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(message) and "\n" not in err, err


@pytest.mark.cli
def test_a_benchmark_session_the_device_aborts_is_its_row_and_a_failing_benchmark_its_own(monkeypatch, capsys,
                                                                                          tmp_path):
    """``ddtune-bench --only device`` on a machine too busy for 100 Hz: a session the plant aborts
    (here an emulator that stops answering) is its row's value, the watchdog's reason in it, and
    the other figures still print; a benchmark that raises is a "not measured" row and exit 1."""
    from contextlib import contextmanager as cm

    from pipeline.tools import bench, bench_device

    @cm
    def stopping(*args, log=None):  # (the bench's emulator, forked, answering 50 requests)
        with emulator_process("--stop-after=50", log=log, serve=args[-2:]) as url:
            yield url

    monkeypatch.setattr(bench_device, "_emulator", stopping)
    label, value, target = bench_device._row("serial", lambda: bench_device._motor_misses(bench_device.SERIAL, 10.0))
    assert (label, target) == ("serial", "< 1 %")
    assert value.startswith("aborted: plant.watchdog_s: ") and "too busy for 100 Hz" in value, value
    # the Ctrl-C session aborted before its interrupt (due 2 s in): the interrupt is cancelled, none arrives later
    _, value, _ = bench_device._row("Ctrl-C", lambda: bench_device._ctrl_c_ms(tmp_path))
    assert value.startswith("aborted: plant.watchdog_s: "), value
    time.sleep(2.2)

    def broken():
        raise RuntimeError("the emulator did not start")

    monkeypatch.setattr(bench, "BENCHMARKS", [("vrft", broken, False), ("loops", lambda: [("a", "1", "")], False)])
    assert bench.main(["--only", "vrft", "loops"]) == 1
    out, err = capsys.readouterr()
    assert "| vrft benchmark | not measured: RuntimeError: the emulator did not start |  |" in out
    assert "| a | 1 |  |" in out and "error: the vrft benchmark failed (in the table)" in err

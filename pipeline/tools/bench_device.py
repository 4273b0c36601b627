"""The live-device benchmark of :mod:`pipeline.tools.bench`: sessions against the emulator
(``ddtune-emulate`` in its own process) at 100 Hz, with the pacer's deadline misses, and the time
from each fault to the safe input, read off the emulator's own log of the requests it received."""

from __future__ import annotations

import _thread
import contextlib
import csv
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from methods.core.controllers import pid
from methods.core.errors import PlantError, one_line
from methods.core.seeds import Streams
from methods.frit_rls import FRITRLS
from pipeline.data.sources import Square
from pipeline.stages.loop import closed_loop
from pipeline.stages.tune import tune_online
from plants.device import DevicePlant

TS = 0.01


@contextlib.contextmanager
def _emulator(*args: str, log: Path | None = None) -> Iterator[str]:
    cmd = [sys.executable, "-m", "pipeline.tools.emulate", *args, *(["--log", str(log)] if log else [])]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        if not line.startswith("serving "):
            raise RuntimeError(f"the emulator did not start: {' '.join(cmd)}")
        yield line.split()[-1]
    finally:
        proc.terminate()
        proc.wait(30)


def _requests(log: Path) -> list[dict[str, str]]:
    with open(log) as f:
        return list(csv.DictReader(f))


def _misses(plant: DevicePlant) -> str:
    m = plant.run_metrics()
    late = f"at worst {m['max_late_ms']:.2f} ms late" if m["deadline_misses"] else \
        f"at least {m['min_slack_ms']:.2f} ms to spare before each tick"
    return f"{m['deadline_miss_pct']:.2f} % of {m['device_samples']:.0f} samples missed, {late}"


def _motor_loop(url: str, seconds: float, **kw) -> DevicePlant:
    plant = DevicePlant(url, TS, [0.0, 5.0], **kw)
    c = pid(TS).tf(np.array([0.4211, 3.813, 0.011625]))
    n = int(seconds / TS)
    closed_loop(plant, c, np.r_[np.full(n // 2, 20.0), np.full(n - n // 2, 30.0)])
    return plant


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: The emulated DC motor of the motor sessions, and the serial line they serve it on.
MOTOR = ("plant=dc_motor", "plant.noise_std_rpm=0")
SERIAL = ("--serial", "socket://127.0.0.1:0")


def _row(label: str, session: Callable[[], str], target: str = "< 1 %") -> tuple[str, str, str]:
    """A session's row: its figure, or the reason the plant aborted it (against the local emulator:
    a machine too busy for 100 Hz, a deadline missed by far or a reply that came too late)."""
    try:
        value = session()
    except PlantError as err:
        value = (f"aborted: {one_line(err)} (against the local emulator: the machine was too busy for 100 Hz; "
                 "run the benchmark on a quiet machine)")
    return label, value, target


def _motor_misses(serve: Sequence[str], seconds: float, **kw) -> str:
    """The deadline misses of a session of ``seconds`` on the emulated motor served at ``serve``."""
    with _emulator(*MOTOR, *serve) as url:
        plant = _motor_loop(url, seconds, **kw)
        plant.close()
    return _misses(plant)


def _frit_rls_misses() -> str:
    """The deadline misses of FRIT-RLS tuning online on the emulated USM, and its real-time factor."""
    with _emulator("plant=usm", "plant.sample_time=0.01", "plant.noise_std=0", *SERIAL) as url:
        usm = DevicePlant(url, TS, [-100.0, 100.0])
        method = FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}, compensator_a=20.0)
        try:
            _, res = tune_online(method, usm, Square(amplitude=4.5, period=5.0, duration=10.0),
                                 pid(TS, form="filtered", tau=0.1), np.array([1.0, 1.0, 0.1]), Streams(0))
        finally:
            usm.close()
    return f"{_misses(usm)}; {res.metrics['realtime_factor']:.3f}× real time"


def _silent_ms(tmp: Path) -> str:
    """From the request a silent device does not answer to the safe input, read off the emulator's log."""
    log = tmp / "silent.csv"
    with _emulator(*MOTOR, *SERIAL, "--stop-after", "200", log=log) as url, \
            contextlib.suppress(PlantError):  # (the session ends on the silence it measures)
        _motor_loop(url, 5.0)
    req = _requests(log)
    last = max(i for i, r in enumerate(req[:-1]) if r["command"] == "U" and req[i + 1]["command"] == "Y?")
    silent, safe = req[last + 1], next(r for r in req[last + 2:] if r["command"] == "U")
    return f"{(float(safe['t_s']) - float(silent['t_s'])) * 1e3:.1f} ms (safe input {safe['value']})"


def _ctrl_c_ms(tmp: Path) -> str:
    """From Ctrl-C, 2 s into a session, to the safe input, read off the emulator's log."""
    log = tmp / "ctrl_c.csv"
    with _emulator(*MOTOR, *SERIAL, log=log) as url:
        sent: list[float] = []
        cancel = threading.Event()

        def interrupt() -> None:
            if not cancel.wait(2.0):
                sent.append(time.time())
                _thread.interrupt_main()

        thread = threading.Thread(target=interrupt, daemon=True)
        thread.start()
        try:
            _motor_loop(url, 5.0)
        except KeyboardInterrupt:
            pass
        except PlantError:  # (aborted before the interrupt: nothing to measure)
            try:
                cancel.set()
                thread.join()
                time.sleep(0.1)  # (an interrupt sent just before the cancel lands here, not later)
            except KeyboardInterrupt:
                pass
            raise
    safe = next(r for r in _requests(log) if r["command"] == "U" and float(r["t_s"]) >= sent[0])
    return f"{(float(safe['t_s']) - sent[0]) * 1e3:.1f} ms (safe input {safe['value']})"


def device_sessions() -> list[tuple[str, str, str]]:
    """Deadline misses of 100 Hz sessions (serial and OPC UA, and FRIT-RLS online), and the time
    from a silent device, and from Ctrl-C, to the safe input. A session the plant aborts (on a busy
    machine: a deadline missed by far, a reply that did not come in time) is its row's value."""
    rows = [_row("closed loop on the serial emulator, 10 s at 100 Hz", lambda: _motor_misses(SERIAL, 10.0)),
            _row("FRIT-RLS online on the serial emulator (USM), 10 s at 100 Hz", _frit_rls_misses),
            _row("closed loop on the OPC UA emulator, 5 s at 100 Hz",
                 lambda: _motor_misses(("--opcua", f"opc.tcp://127.0.0.1:{_free_port()}/"), 5.0, transport="opcua",
                                       input_node="ns=2;s=u", output_node="ns=2;s=y"))]
    safe = f"≤ {TS * 1e3:.0f} ms"
    with tempfile.TemporaryDirectory() as tmp:
        rows += [_row("device silent: unanswered request → safe input (watchdog: half a period)",
                      lambda: _silent_ms(Path(tmp)), safe),
                 _row("Ctrl-C → safe input", lambda: _ctrl_c_ms(Path(tmp)), safe)]
    return rows

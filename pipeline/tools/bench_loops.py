"""The simulation loops' benchmarks of :mod:`pipeline.tools.bench`: the online FRIT-RLS run and the
closed loops of the nonlinear plants, each compiled (numba) and in Python, with the figures that show
both give the same numbers."""

from __future__ import annotations

import time

from methods.core.controllers import pid
from methods.core.seeds import Streams
from methods.frit_rls import FRITRLS
from pipeline.data.sources import Square
from pipeline.stages.loop import closed_loop
from pipeline.stages.tune import tune_online
from plants.usm import UltrasonicMotor


def frit_rls_online() -> list[tuple[str, str, str]]:
    """Wall time of the 80 s, 1 kHz online FRIT-RLS run of the 1-DOF preset (USM, load 28–48 s),
    compiled (numba, the ``fast`` extra) and in Python, with the SSE of both."""
    import os
    from unittest import mock

    import numpy as np

    from pipeline.stages.compiled import ENV, available

    rows = []
    for label, value in (("compiled", "auto"), ("Python", "0")):
        with mock.patch.dict(os.environ, {ENV: value}):  # (the user's own setting back afterwards)
            if label == "compiled" and not available():
                rows.append(("FRIT-RLS online, compiled", "numba is not installed (pip install -e '.[fast]')", ""))
                continue
            plant = UltrasonicMotor(load_schedule=[[28.0, 48.0]])
            c = pid(1e-3, form="filtered", tau=0.1)
            method = FRITRLS({"num": [1.0], "den": [0.0025, 0.1, 1.0]}, compensator_a=20.0)
            _, res = tune_online(method, plant, Square(amplitude=4.5, period=5.0, duration=80.0), c,
                                 np.array([1.0, 1.0, 0.1]), Streams(0))
        dt = res.metrics["online_time_s"]  # (the online loop; the frozen-gains loop beside it is timed apart)
        rows.append((f"FRIT-RLS online, 80 s at 1 kHz (1-DOF, USM), {label}",
                     f"{dt:.3f} s ({80 / dt:.0f}× real time), SSE {res.metrics['J_online']:.6g}",
                     "≥ 1000× real time" if label == "compiled" else "≥ 100× real time"))
    return rows


def nonlinear_loops(repeat: int = 5) -> list[tuple[str, str, str]]:
    """Wall time of one closed loop of the USM and of the DC motor under a fixed controller, compiled
    (numba) and in Python (best of ``repeat``), and the largest difference between their outputs."""
    import os
    from unittest import mock

    import numpy as np

    from methods.core.deadzone import DeadZoneCompensator
    from methods.core.results import LoopController
    from pipeline.stages.compiled import ENV, available
    from plants.dc_motor import DCMotor

    usm_t = np.arange(20000) * 1e-3
    cases = {"USM, 20 s at 1 kHz, PID + dead-zone compensator": (
                 UltrasonicMotor(load=True), 20.0,
                 LoopController(pid(1e-3).tf(np.array([1.2, 9.0, 0.01])), compensator=DeadZoneCompensator(30.0)),
                 90.0 * np.sin(2 * np.pi * 0.5 * usm_t)),
             "DC motor, 10 s at 100 Hz, PID": (
                 DCMotor(), 10.0, LoopController(pid(0.01).tf(np.array([0.42, 3.8, 0.012]))),
                 np.where(np.arange(1000) < 100, 20.0, 30.0))}
    rows = []
    for label, (plant, seconds, lc, r) in cases.items():
        if not available():
            rows.append((label, "numba is not installed (pip install -e '.[fast]')", ""))
            continue
        best, out = {}, {}
        for mode, value in (("compiled", "auto"), ("Python", "0")):
            with mock.patch.dict(os.environ, {ENV: value}):
                closed_loop(plant, lc, r, 0)  # (compiled or loaded from numba's cache first)
                times = []
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    out[mode] = closed_loop(plant, lc, r, 0)
                    times.append(time.perf_counter() - t0)
                best[mode] = min(times)
        diff = float(np.nanmax(np.abs(out["compiled"].y - out["Python"].y)))
        rows.append((f"closed loop, {label}",
                     f"compiled {best['compiled'] * 1e3:.2f} ms ({seconds / best['compiled']:.0f}× real time), "
                     f"Python {best['Python'] * 1e3:.0f} ms: {best['Python'] / best['compiled']:.0f}× faster; "
                     f"largest difference in y {diff:g}", "the same numbers"))
    return rows

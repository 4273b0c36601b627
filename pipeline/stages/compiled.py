"""The loops of the nonlinear plants compiled: the ultrasonic motor and the DC motor under a fixed
controller (every acquire and validate on them), and the USM under the FRIT-RLS tuner.

:func:`pipeline.stages.loop.simulate` steps a plant and an online tuner sample by sample in Python
(about 10 µs a sample). For the pair that users sweep over many seeds and load scenarios, the USM
(:class:`plants.usm.UltrasonicMotor`) under FRIT-RLS (:class:`methods.frit_rls.OnlineTuner`, 1-DOF
and 2-DOF), this module runs the same loop as one numba-compiled function: the same equations in the
same order on the same floats, so that u, y and the gains equal the Python loop's to the last bit
(a test holds them equal). Each side states its own parameters (``kernel_spec``); the kernel here
only composes them, sample by sample:

    y(k) = plant output (noise drawn beforehand from the plant's own stream, in the same order)
    u(k) = tuner step (8), (2)/(9), (3), (5)–(7), then the PID or the 2-DOF law
    plant apply u(k) (limits, quantum, delay, dead zone, ripple, load, ZOH of the lag)

The same holds for :func:`pipeline.stages.loop.closed_loop` and :func:`~pipeline.stages.loop.open_loop`
on the USM and the DC motor (:func:`loop_compiled`): a :class:`~methods.core.results.LoopController`
(1-DOF, 2-DOF, the dead-zone compensator) or an open-loop input drives the plant's compiled step.

numba is an optional dependency (the ``fast`` extra): without it, or with ``DDTUNE_COMPILED=0`` in
the environment, or for any other plant or tuner, the Python loop runs. The kernel
(:mod:`pipeline.stages.kernels`) is compiled once per machine, in about 7 s, into numba's cache beside
it, and loaded from there in about 0.1 s by every later process.
"""

from __future__ import annotations

import importlib.util
import os
import time
from pathlib import Path

import numpy as np

from methods.base import Tuner
from methods.core.results import LoopController
from methods.core.transfer import DiscreteTF
from plants.base import Plant

#: ``DDTUNE_COMPILED=0`` runs the Python loop even where numba is installed.
ENV = "DDTUNE_COMPILED"


def available() -> bool:
    """Whether the compiled loop can run here (numba importable, not switched off)."""
    return os.environ.get(ENV, "auto").strip().lower() not in ("0", "false", "no", "off") \
        and importlib.util.find_spec("numba") is not None


def simulate_compiled(plant: Plant, tuner: Tuner, r: np.ndarray, seed: int | None
                      ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(u, y, wall time of the loop) of ``plant`` under ``tuner`` compiled, with the tuner's gain
    history and gains set as the Python loop leaves them; None where the pair has no kernel."""
    if plant.kernel != "usm" or not available():
        return None
    t = tuner.kernel_spec()
    if t is None:
        return None
    n = r.size
    plant.reset(seed)
    p = plant.kernel_spec(n)  # (the kernel reads its parameters, never writes them)
    from pipeline.stages.kernels import online_loop as kernel  # (numba imported only here)

    r = np.ascontiguousarray(r, dtype=float)
    first_call(kernel, r[:1], *p.values(), *t.values())  # (compiled or loaded before the clock starts)
    t0 = time.perf_counter()
    u, y, history = kernel(r, *p.values(), *t.values())
    elapsed = time.perf_counter() - t0
    tuner.history = history
    tuner.theta = [float(v) for v in history[-1]] if n else list(tuner.theta)
    return u, y, elapsed


_READY: set[tuple[str, int]] = set()


def first_call(kernel, *args):
    """``kernel(*args)``; its first call in a process (which compiles it, or loads it from numba's
    cache) holds a lock file beside the cache, so that processes started together (a sweep's
    workers, the test suite's) compile it once and the others load it (about 7 s of CPU each
    saved on a fresh install). Where the lock cannot be taken (no fcntl, a read-only folder) it
    simply runs."""
    key = (kernel.__name__, len(args))
    if key in _READY:
        return kernel(*args)
    try:
        import fcntl

        from pipeline.stages import kernels

        folder = Path(kernels.__file__).parent / "__pycache__"  # (numba's cache; absent under PYTHONDONTWRITEBYTECODE)
        folder.mkdir(exist_ok=True)
        lock = open(folder / "ddtune-kernels.lock", "w")  # noqa: SIM115 - held across the call
    except (ImportError, OSError):
        return kernel(*args)
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            out = kernel(*args)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    _READY.add(key)
    return out


#: The compiled loop of each plant kernel (:attr:`plants.base.Plant.kernel`) under a fixed controller.
LOOPS = {"usm": "usm_loop", "dc_motor": "dc_motor_loop"}


def loop_compiled(plant: Plant, controller: LoopController | None, r: np.ndarray, seed: int | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(u, y, y_true) of ``plant`` in the loop of ``controller`` on ``r`` (None: open loop, u = r),
    compiled, with the numbers of the Python loop; None where the plant has no compiled loop."""
    if plant.kernel not in LOOPS or not available():
        return None
    from pipeline.stages import kernels

    plant.reset(seed)
    p = plant.kernel_spec(r.size)
    c = controller_spec(controller)
    loop = getattr(kernels, LOOPS[plant.kernel])
    return first_call(loop, np.ascontiguousarray(r, dtype=float), *p.values(), *c.values())


def controller_spec(controller: LoopController | None) -> dict[str, object]:
    """A loop controller's filters for the compiled loops, as :class:`~methods.core.transfer.FilterState`
    pads them (numerator and denominator of one length), the mode (0: 1-DOF on e = r − y, 1: 2-DOF,
    2: open loop) and the dead-zone compensator's a (0: none)."""
    def padded(tf: DiscreteTF | None) -> tuple[np.ndarray, np.ndarray]:
        if tf is None:
            return np.ones(1), np.ones(1)
        size = max(tf.a.size, tf.b.size)
        return (np.pad(np.asarray(tf.b, dtype=float), (0, size - tf.b.size)),
                np.pad(np.asarray(tf.a, dtype=float), (0, size - tf.a.size)))

    if controller is None:
        fb, ref, mode, comp = padded(None), padded(None), 2, 0.0
    else:
        fb, ref = padded(controller.feedback), padded(controller.reference)
        mode = 0 if controller.reference is None else 1
        comp = float(controller.compensator.a) if controller.compensator is not None else 0.0
    return {"mode": mode, "fb_b": fb[0], "fb_a": fb[1], "ref_b": ref[0], "ref_a": ref[1], "comp_a": comp}

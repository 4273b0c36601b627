"""The online loop compiled: the ultrasonic motor and the FRIT-RLS tuner stepped in one kernel.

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

numba is an optional dependency (the ``fast`` extra): without it, or with ``DDTUNE_COMPILED=0`` in
the environment, or for any other plant or tuner, the Python loop runs. The kernel is compiled once
per machine (numba's cache beside this file) and loaded in a fraction of a second afterwards.
"""

from __future__ import annotations

import importlib.util
import os
import time

import numpy as np

from methods.base import Tuner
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
    kernel = _kernel()
    r = np.ascontiguousarray(r, dtype=float)
    kernel(r[:1], *p.values(), *t.values())  # (compiled or loaded from the cache before the clock starts)
    t0 = time.perf_counter()
    u, y, history = kernel(r, *p.values(), *t.values())
    elapsed = time.perf_counter() - t0
    tuner.history = history
    tuner.theta = [float(v) for v in history[-1]] if n else list(tuner.theta)
    return u, y, elapsed


_KERNEL = None


def _kernel():
    global _KERNEL
    if _KERNEL is None:
        _KERNEL = _build()
    return _KERNEL


def _build():
    from numba import njit

    @njit(cache=True, inline="always")
    def df2t(b, a, z, x):
        """One sample of B/A (direct form II transposed, state z), as FilterState.step."""
        last = z.size - 1
        y = b[0] * x + (z[0] if last >= 0 else 0.0)
        for i in range(last):
            z[i] = b[i + 1] * x - a[i + 1] * y + z[i + 1]
        if last >= 0:
            z[last] = b[last + 1] * x - a[last + 1] * y
        return y

    @njit(cache=True)
    def kernel(r, ts, input_limit, input_quantum, dz_pos, dz_neg, load_dz, speed_gain, load_speed_gain, tau,
               alpha_p, speed_limit, friction_ripple, ripple_period, encoder, noise_std, noise, speed_ripple,
               stiction, stick_speed, delay, load, schedule, cb, ca,
               fb_b, fb_a, om_b, om_a, m_b, m_a, theta0, gamma, lam, alpha, nonnegative, comp_a, reg_a,
               feedback_gain, two_dof, frozen):
        n = r.size
        p_n = theta0.size
        u_out = np.empty(n)
        y_out = np.empty(n)
        history = np.empty((n, p_n))
        # the plant's state (UltrasonicMotor.reset)
        theta_s, v = 0.0, 0.0
        pending = np.zeros(max(delay, 1))
        head = 0
        cz = np.zeros(max(cb.size, ca.size) - 1)
        # the tuner's state (OnlineTuner.reset)
        xi_z = np.zeros((p_n, fb_b.shape[1] - 1))
        e_z = np.zeros((p_n, fb_b.shape[1] - 1))
        om_z = np.zeros(om_b.size - 1)
        mu_z = np.zeros(m_b.size - 1)
        mr_z = np.zeros(m_b.size - 1)
        th = theta0.copy()  # θ̂ of the RLS
        theta = theta0.copy()  # the implemented θ
        prev = theta0.copy()
        pm = np.eye(p_n) * gamma
        xi = np.empty(p_n)
        pxi = np.empty(p_n)
        for k in range(n):
            # -- y(k): UltrasonicMotor.output
            yk = theta_s if cb.size == 0 else (cz[0] if cz.size else 0.0)
            if noise_std:
                yk += noise_std * noise[k]
            if encoder:
                yk = encoder * np.rint(yk / encoder)
            y_out[k] = yk
            rk = r[k]
            # -- u(k): OnlineTuner.step
            if not frozen:
                for i in range(p_n):
                    val = (1 - alpha) * theta[i] + alpha * prev[i]  # (8)
                    theta[i] = val if (val > 0.0 or not nonnegative) else 0.0
            if two_dof:
                for i in range(p_n):
                    xi[i] = df2t(fb_b[i], fb_a[i], xi_z[i], yk)  # (9)
            else:
                w = df2t(om_b, om_a, om_z, yk)
                for i in range(p_n):
                    xi[i] = df2t(fb_b[i], fb_a[i], xi_z[i], w)  # (2)
            d = mu_z[0] if mu_z.size else 0.0  # (3)
            if not frozen:  # RLS.update, (5)–(7)
                denom, err = lam, d
                for i in range(p_n):
                    acc = 0.0
                    for j in range(p_n):
                        acc += pm[i, j] * xi[j]
                    pxi[i] = acc
                for i in range(p_n):
                    denom += xi[i] * pxi[i]
                    err -= xi[i] * th[i]
                inv, inv_lam = 1.0 / denom, 1.0 / lam
                for i in range(p_n):
                    hi = pxi[i] * inv
                    for j in range(i, p_n):
                        val = (pm[i, j] - hi * pxi[j]) * inv_lam
                        pm[i, j] = val
                        pm[j, i] = val
                    th[i] += hi * err
                for i in range(p_n):
                    prev[i] = th[i]
            if two_dof:
                y_d = mr_z[0] if mr_z.size else 0.0
                df2t(m_b, m_a, mr_z, rk)
                ff = 0.0
                for i in range(p_n):
                    ff += theta[i] * df2t(fb_b[i], fb_a[i], e_z[i], rk)
                u_c = ff + feedback_gain * (y_d - yk)
            else:
                e = rk - yk
                u_c = 0.0
                for i in range(p_n):
                    u_c += theta[i] * df2t(fb_b[i], fb_a[i], e_z[i], e)
            u_reg = u_c
            if reg_a:
                u_reg = np.sign(u_c) * max(abs(u_c) - reg_a, 0.0)
            df2t(m_b, m_a, mu_z, u_reg)
            for i in range(p_n):
                history[k, i] = theta[i]
            if comp_a:
                u_c = u_c + comp_a if u_c > 0 else (u_c - comp_a if u_c < 0 else 0.0)
            # -- apply u(k): UltrasonicMotor.apply
            ua = min(max(u_c, -input_limit), input_limit)
            if input_quantum:
                ua = input_quantum * np.rint(ua / input_quantum)
            if delay:
                u_now = pending[head]
                pending[head] = ua
                head = (head + 1) % delay
            else:
                u_now = ua
            tk = k * ts
            loaded = load
            if schedule.shape[0]:
                loaded = False
                for j in range(schedule.shape[0]):
                    if schedule[j, 0] <= tk < schedule[j, 1]:
                        loaded = True
                        break
            ripple = 1.0 + friction_ripple * np.sin(2 * np.pi * theta_s / ripple_period)
            extra = load_dz if loaded else 0.0
            if stiction and abs(v) < stick_speed:
                ripple *= 1.0 + stiction
            if u_now > 0:
                drive = max(u_now - (dz_pos + extra) * ripple, 0.0)
            else:
                drive = min(u_now + (dz_neg + extra) * ripple, 0.0)
            v_ss = speed_gain * (load_speed_gain if loaded else 1.0) * drive
            if speed_ripple:
                v_ss *= 1.0 + speed_ripple * np.cos(2 * np.pi * theta_s / ripple_period)
            if speed_limit:
                v_ss = speed_limit * np.tanh(v_ss / speed_limit)
            dv = v - v_ss
            theta_s += v_ss * ts + dv * tau * (1.0 - alpha_p)
            v = v_ss + dv * alpha_p
            if cb.size:
                df2t(cb, ca, cz, theta_s)
            u_out[k] = ua
        return u_out, y_out, history

    return kernel

"""The numba kernels of :mod:`pipeline.stages.compiled`, at module level so that numba's cache
(``cache=True``, files beside this module) finds them again in the next process: a kernel defined
inside a function, with another compiled function in its closure, is never found there and is compiled
afresh by every process (about 7 s). Importing this module imports numba."""

from __future__ import annotations

import numpy as np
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


# -- the ultrasonic motor (plants.usm.UltrasonicMotor), its state [θ, v, head of the delay line] --------

@njit(cache=True, inline="always")
def usm_reset(delay, cb, ca):
    """UltrasonicMotor.reset: (state, delay line, the coupling's filter state)."""
    return np.zeros(3), np.zeros(max(delay, 1)), np.zeros(max(cb.size, ca.size, 1) - 1)


@njit(cache=True, inline="always")
def usm_true_output(state, cz, cb):
    """UltrasonicMotor.true_output: the angle behind the shaft coupling, if any."""
    return state[0] if cb.size == 0 else (cz[0] if cz.size else 0.0)


@njit(cache=True, inline="always")
def usm_output(state, cz, cb, encoder, noise_k):
    """UltrasonicMotor.output, with this sample's noise drawn beforehand."""
    yk = usm_true_output(state, cz, cb)
    if noise_k:
        yk += noise_k
    if encoder:
        yk = encoder * np.rint(yk / encoder)
    return yk


@njit(cache=True, inline="always")
def usm_apply(u, k, state, pending, cz, ts, input_limit, input_quantum, dz_pos, dz_neg, load_dz, speed_gain,
              load_speed_gain, tau, alpha_p, speed_limit, friction_ripple, ripple_period, speed_ripple, stiction,
              stick_speed, delay, load, schedule, cb, ca):
    """UltrasonicMotor.apply at sample k: returns the applied (limited, quantised) input."""
    theta_s, v = state[0], state[1]
    ua = min(max(u, -input_limit), input_limit)
    if input_quantum:
        ua = input_quantum * np.rint(ua / input_quantum)
    if delay:
        head = int(state[2])
        u_now = pending[head]
        pending[head] = ua
        state[2] = (head + 1) % delay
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
    state[0] = theta_s
    state[1] = v_ss + dv * alpha_p
    if cb.size:
        df2t(cb, ca, cz, theta_s)
    return ua


# -- the geared DC motor (plants.dc_motor.DCMotor), its state x and delay line -------------------------

@njit(cache=True, inline="always")
def dc_true_output(c, x):
    """DCMotor.true_output: the F/V converter's output."""
    return np.dot(c, x)


@njit(cache=True, inline="always")
def dc_output(c, x, adc_range, adc_quantum, noise_k):
    """DCMotor.output, with this sample's noise drawn beforehand."""
    yk = dc_true_output(c, x)
    if noise_k:
        yk += noise_k
    yk = min(max(yk, 0.0), adc_range)
    if adc_quantum:
        yk = adc_quantum * np.rint(yk / adc_quantum)
    return yk


@njit(cache=True, inline="always")
def dc_apply(u, x, pending, head, a, b, lo, hi, input_quantum, friction, delay):
    """DCMotor.apply: (the applied input, the new state x, the new head of the delay line)."""
    ua = min(max(u, lo), hi)
    if input_quantum:
        ua = lo + input_quantum * np.rint((ua - lo) / input_quantum)
    applied = ua
    if delay:
        u_now = pending[head]
        pending[head] = ua
        head = (head + 1) % delay
        ua = u_now
    drive = max(ua - friction, 0.0)
    return applied, a @ x + b * drive, head


# -- a LoopController (methods.core.results), as pipeline.stages.loop.closed_loop steps it ------------

@njit(cache=True, inline="always")
def control(rk, yk, mode, fb_b, fb_a, fb_z, ref_b, ref_a, ref_z, comp_a):
    """u(k) before the plant: mode 0 C(z)(r − y), 1 C_r(z) r − C_y(z) y, 2 open loop (u = r); then D̂_a."""
    if mode == 2:
        return rk
    if mode == 0:
        v = df2t(fb_b, fb_a, fb_z, rk - yk)
    else:
        v = df2t(ref_b, ref_a, ref_z, rk) - df2t(fb_b, fb_a, fb_z, yk)
    if comp_a:
        v = v + comp_a if v > 0 else (v - comp_a if v < 0 else 0.0)
    return v


@njit(cache=True, inline="always")
def diverged(yk):
    return not np.isfinite(yk) or abs(yk) > 1e150


@njit(cache=True)
def usm_loop(r, ts, input_limit, input_quantum, dz_pos, dz_neg, load_dz, speed_gain, load_speed_gain, tau,
             alpha_p, speed_limit, friction_ripple, ripple_period, encoder, noise_std, noise, speed_ripple,
             stiction, stick_speed, delay, load, schedule, cb, ca, mode, fb_b, fb_a, ref_b, ref_a, comp_a):
    """The USM in the loop of a LoopController (or open loop): (u, y, y_true), NaN after a divergence."""
    n = r.size
    u_out, y_out, y_true = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    state, pending, cz = usm_reset(delay, cb, ca)
    fb_z, ref_z = np.zeros(fb_b.size - 1), np.zeros(max(ref_b.size - 1, 0))
    for k in range(n):
        y_true[k] = usm_true_output(state, cz, cb)
        yk = usm_output(state, cz, cb, encoder, noise_std * noise[k] if noise_std else 0.0)
        y_out[k] = yk
        v = control(r[k], yk, mode, fb_b, fb_a, fb_z, ref_b, ref_a, ref_z, comp_a)
        u_out[k] = usm_apply(v, k, state, pending, cz, ts, input_limit, input_quantum, dz_pos, dz_neg, load_dz,
                             speed_gain, load_speed_gain, tau, alpha_p, speed_limit, friction_ripple,
                             ripple_period, speed_ripple, stiction, stick_speed, delay, load, schedule, cb, ca)
        if mode != 2 and diverged(yk):  # (as closed_loop: NaN from here; an open loop runs on)
            break
    return u_out, y_out, y_true


@njit(cache=True)
def dc_motor_loop(r, a, b, c, lo, hi, input_quantum, adc_quantum, adc_range, friction, noise_std, noise, delay,
                  mode, fb_b, fb_a, ref_b, ref_a, comp_a):
    """The DC motor in the loop of a LoopController (or open loop): (u, y, y_true), NaN after a divergence."""
    n = r.size
    u_out, y_out, y_true = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    x = np.zeros(a.shape[0])
    pending = np.zeros(max(delay, 1))
    head = 0
    fb_z, ref_z = np.zeros(fb_b.size - 1), np.zeros(max(ref_b.size - 1, 0))
    for k in range(n):
        y_true[k] = dc_true_output(c, x)
        yk = dc_output(c, x, adc_range, adc_quantum, noise_std * noise[k] if noise_std else 0.0)
        y_out[k] = yk
        v = control(r[k], yk, mode, fb_b, fb_a, fb_z, ref_b, ref_a, ref_z, comp_a)
        u_out[k], x, head = dc_apply(v, x, pending, head, a, b, lo, hi, input_quantum, friction, delay)
        if mode != 2 and diverged(yk):  # (as closed_loop: NaN from here; an open loop runs on)
            break
    return u_out, y_out, y_true


# -- the online loop: the USM under FRIT-RLS (methods.frit_rls.OnlineTuner) ---------------------------

@njit(cache=True)
def online_loop(r, ts, input_limit, input_quantum, dz_pos, dz_neg, load_dz, speed_gain, load_speed_gain, tau,
                alpha_p, speed_limit, friction_ripple, ripple_period, encoder, noise_std, noise, speed_ripple,
                stiction, stick_speed, delay, load, schedule, cb, ca,
                fb_b, fb_a, om_b, om_a, m_b, m_a, theta0, gamma, lam, alpha, nonnegative, comp_a, reg_a,
                feedback_gain, two_dof, frozen):
    """The USM under the online tuner: (u, y, the gains of every sample)."""
    n = r.size
    p_n = theta0.size
    u_out = np.empty(n)
    y_out = np.empty(n)
    history = np.empty((n, p_n))
    state, pending, cz = usm_reset(delay, cb, ca)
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
        yk = usm_output(state, cz, cb, encoder, noise_std * noise[k] if noise_std else 0.0)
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
        ua = usm_apply(u_c, k, state, pending, cz, ts, input_limit, input_quantum, dz_pos, dz_neg, load_dz,
                       speed_gain, load_speed_gain, tau, alpha_p, speed_limit, friction_ripple, ripple_period,
                       speed_ripple, stiction, stick_speed, delay, load, schedule, cb, ca)
        u_out[k] = ua
    return u_out, y_out, history

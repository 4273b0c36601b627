"""Online FRIT with recursive least squares (section III of the FRIT-RLS paper), 1-DOF.

Inside the closed loop, at every sample k:

    ξ(k) = φ(z)(1 − M(z)) y(k)                          (2)
    d(k) = M(z) u(k)                                     (3)
    h(k) = P(k−1)ξ(k) / (λ + ξ(k)ᵀP(k−1)ξ(k))            (5)
    P(k) = (P(k−1) − h(k)ξ(k)ᵀP(k−1)) / λ                (6)
    θ̂(k) = θ̂(k−1) + h(k)(d(k) − ξ(k)ᵀθ̂(k−1))             (7)
    θ(k) = (1 − α)θ(k−1) + α θ̂(k−1)                      (8)

with P(0) = γI, θ̂(0) = θ(0) = θ₀, the implemented gains kept non-negative, and the PID
u = θᵀφ(z) e. The method never simulates the plant: :class:`OnlineTuner` is the controller the
pipeline's loop steps (measure y(k) → u(k)), and it sees only r(k), y(k) and its own u(k).

The 2-DOF form of section IV (``method=frit_rls_2dof``) tunes the feedforward C_ff = θᵀψ(z) of
u = C_ff(θ) r + C_fb (M r − y) with a fixed feedback C_fb = K_P, from ξ(k) = ψ(z) y(k) (eq 9).

Dead zones (the USM): ``compensator_a`` puts a fixed compensator D̂_a after the PID (the loop then
sees u_c = PID output); ``regressor_a`` uses d(k) = M(z) D_a(u(k)) instead of M u(k), the
dead-zone-aware regressor for a loop without compensator.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from methods.base import OnlineMethod, OnlineRun, ReferenceModelMixin
from methods.core import checks
from methods.core.controllers import LinearController
from methods.core.deadzone import DeadZoneCompensator
from methods.core.errors import ConfigError
from methods.core.results import LoopController, OnlineTrace, TuningResult
from methods.core.transfer import DiscreteTF, FilterState


class RLS:
    """Recursive least squares with forgetting factor, eqs (5)–(7), on plain floats (fast per sample).

    >>> rls = RLS(np.zeros(1), gamma=100.0, lam=1.0)
    >>> for _ in range(50):
    ...     _ = rls.update([1.0], 2.0)
    >>> round(rls.theta[0], 3)
    2.0
    """

    def __init__(self, theta0: np.ndarray, gamma: float, lam: float):
        checks.number(lam, "lam", 0, 1, open_low=True)  # the forgetting factor λ ∈ (0, 1]
        checks.positive(gamma, "gamma")  # P(0) = γI
        n = len(theta0)
        self.theta = [float(v) for v in theta0]
        self.p = [[float(gamma) if i == j else 0.0 for j in range(n)] for i in range(n)]
        self.lam = float(lam)
        if n == 3:  # (the PID's three gains: this runs every sample)
            self.update = self._unrolled3()  # type: ignore[method-assign]

    def update(self, xi, d: float) -> list[float]:
        """One step of eqs (5)–(7) with regressor ξ(k) and target d(k); returns θ̂(k)."""
        p, th, lam = self.p, self.theta, self.lam
        n = len(th)
        pxi = [0.0] * n
        for i in range(n):
            row = p[i]
            acc = 0.0
            for j in range(n):
                acc += row[j] * xi[j]
            pxi[i] = acc
        denom, err = lam, d
        for i in range(n):
            denom += xi[i] * pxi[i]
            err -= xi[i] * th[i]  # d(k) − ξᵀθ̂(k−1)
        inv, inv_lam = 1.0 / denom, 1.0 / lam
        # P stays symmetric (ξᵀP = (Pξ)ᵀ); updating one triangle and mirroring it keeps it so in
        # floating point, which the textbook form loses over long runs with λ < 1
        for i in range(n):
            hi = pxi[i] * inv  # (5)
            row = p[i]
            for j in range(i, n):
                v = (row[j] - hi * pxi[j]) * inv_lam  # (6)
                row[j] = v
                p[j][i] = v
            th[i] += hi * err  # (7)
        return th

    def _unrolled3(self) -> Callable[[Sequence[float], float], list[float]]:
        """:meth:`update` for three parameters, its loops written out: three times as fast, the same
        floating-point operations in the same order (so the same numbers, to the bit)."""
        p, th, lam = self.p, self.theta, self.lam
        r0, r1, r2 = p

        def update(xi: Sequence[float], d: float) -> list[float]:
            x0, x1, x2 = xi
            q0 = 0.0 + r0[0] * x0 + r0[1] * x1 + r0[2] * x2  # P(k−1)ξ(k)
            q1 = 0.0 + r1[0] * x0 + r1[1] * x1 + r1[2] * x2
            q2 = 0.0 + r2[0] * x0 + r2[1] * x1 + r2[2] * x2
            inv, inv_lam = 1.0 / (lam + x0 * q0 + x1 * q1 + x2 * q2), 1.0 / lam
            err = d - x0 * th[0] - x1 * th[1] - x2 * th[2]  # d(k) − ξᵀθ̂(k−1)
            h = q0 * inv  # (5), row by row; (6) on one triangle, mirrored
            r0[0] = (r0[0] - h * q0) * inv_lam
            r0[1] = r1[0] = (r0[1] - h * q1) * inv_lam
            r0[2] = r2[0] = (r0[2] - h * q2) * inv_lam
            th[0] += h * err  # (7)
            h = q1 * inv
            r1[1] = (r1[1] - h * q1) * inv_lam
            r1[2] = r2[1] = (r1[2] - h * q2) * inv_lam
            th[1] += h * err
            h = q2 * inv
            r2[2] = (r2[2] - h * q2) * inv_lam
            th[2] += h * err
            return th

        return update


def weighted_least_squares(xi: np.ndarray, d: np.ndarray, theta0: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """The batch solution RLS recurses to: min Σ λ^{k−i}(d(i) − ξ(i)ᵀθ)² + λ^k (θ − θ₀)ᵀ(γI)⁻¹(θ − θ₀)."""
    k = d.size
    w = lam ** np.arange(k - 1, -1, -1)
    prior = lam ** k / gamma
    a = (xi * w[:, None]).T @ xi + prior * np.eye(xi.shape[1])
    b = (xi * w[:, None]).T @ d + prior * np.asarray(theta0, dtype=float)
    return np.linalg.solve(a, b)


@dataclass
class OnlineTuner:
    """The online-tuned PID as a per-sample controller (see the module doc for the equations)."""

    basis: tuple[DiscreteTF, ...]
    m: DiscreteTF
    theta0: np.ndarray
    gamma: float
    lam: float
    alpha: float
    nonnegative: bool = True
    compensator_a: float | None = None
    regressor_a: float | None = None
    feedback_gain: float | None = None
    frozen: bool = False
    step: Callable[[float, float], float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.reset()

    @property
    def two_dof(self) -> bool:
        """2-DOF (section IV): u = C_ff(θ) r + C_fb (M r − y), C_fb = ``feedback_gain``, ξ = ψ(z) y (eq 9)."""
        return self.feedback_gain is not None

    def reset(self) -> None:
        self._m_r = FilterState(self.m)
        self._one_minus_m = FilterState(self.m.one_minus())
        self._m_u = FilterState(self.m)
        self._xi_f = [FilterState(b) for b in self.basis]
        self._e_f = [FilterState(b) for b in self.basis]
        self.rls = RLS(self.theta0, self.gamma, self.lam)
        self.theta = [float(v) for v in self.theta0]
        self._comp = DeadZoneCompensator(self.compensator_a) if self.compensator_a else None
        self.history: list[list[float]] = []
        self.step = self._stepper()  # one sample: the gains updated from y(k) and past inputs, then u(k)

    def kernel_spec(self) -> dict[str, Any] | None:
        """The tuner's filters and settings for the compiled online loop
        (:mod:`pipeline.stages.compiled`), in its order, as :meth:`reset` leaves them; None once it
        has stepped (the kernel starts from θ₀)."""
        if self.history:
            return None
        filters = self._xi_f  # (as reset made them: the coefficients of the basis, padded by FilterState)
        size = max(len(f.b) for f in filters)
        pad = lambda c: np.pad(np.asarray(c, dtype=float), (0, size - len(c)))
        m, om = self._m_u, self._one_minus_m
        return {"fb_b": np.array([pad(f.b) for f in filters]), "fb_a": np.array([pad(f.a) for f in filters]),
                "om_b": np.array(om.b, dtype=float), "om_a": np.array(om.a, dtype=float),
                "m_b": np.array(m.b, dtype=float), "m_a": np.array(m.a, dtype=float),
                "theta0": np.array(self.theta0, dtype=float), "gamma": float(self.gamma), "lam": float(self.lam),
                "alpha": float(self.alpha), "nonnegative": bool(self.nonnegative),
                "comp_a": float(self.compensator_a or 0.0), "reg_a": float(self.regressor_a or 0.0),
                "feedback_gain": float(self.feedback_gain or 0.0), "two_dof": bool(self.two_dof),
                "frozen": bool(self.frozen)}

    def _stepper(self, general: bool = False) -> Callable[[float, float], float]:
        """:meth:`step` as a closure over the state :meth:`reset` made (it runs every sample: locals,
        not attributes), with the compiled kernel's floating-point operations in their order (a
        1-DOF PID's written out, :meth:`_stepper3`, unless ``general``)."""
        if len(self.theta) == 3 and self.feedback_gain is None and not self.regressor_a and not general:
            return self._stepper3()
        theta, frozen, nonnegative = self.theta, self.frozen, self.nonnegative
        n = len(theta)
        a = self.alpha
        th, update = self.rls.theta, self.rls.update  # θ̂, updated in place
        xi_steps, e_steps = [f.step for f in self._xi_f], [f.step for f in self._e_f]
        one_minus_m = self._one_minus_m.step
        mu_z, m_u = self._m_u.z, self._m_u.step
        m_r = self._m_r
        feedback_gain, regressor_a, comp = self.feedback_gain, self.regressor_a, self._comp
        keep = self.history.append

        def step(r: float, y: float) -> float:
            if not frozen:
                # (8) uses θ̂(k−1): the RLS estimate before this sample's update
                for i in range(n):
                    v = (1 - a) * theta[i] + a * th[i]
                    theta[i] = v if (v > 0.0 or not nonnegative) else 0.0
                if feedback_gain is not None:
                    xi = [f(y) for f in xi_steps]  # (9): ξ = ψ(z) y
                else:
                    w = one_minus_m(y)
                    xi = [f(w) for f in xi_steps]  # (2): ξ = φ(z)(1 − M) y
                d = mu_z[0] if mu_z else 0.0  # (3): M is strictly proper, d(k) needs u up to k−1 only
                update(xi, d)  # (5)–(7): θ̂ and P in place
            if feedback_gain is not None:
                y_d = m_r.output  # M r(k), strictly proper
                m_r.step(r)
                ff = 0.0
                for i in range(n):
                    ff += theta[i] * e_steps[i](r)  # C_ff(θ) r = θᵀψ(z) r
                u_c = ff + feedback_gain * (y_d - y)  # + C_fb (M r − y)
            else:
                e = r - y
                u_c = 0.0
                for i in range(n):
                    u_c += theta[i] * e_steps[i](e)  # u = θᵀφ(z) e
            u_reg = u_c
            if regressor_a:
                u_reg = float(np.sign(u_c) * max(abs(u_c) - regressor_a, 0.0))
            m_u(u_reg)
            keep(theta.copy())
            return comp(u_c) if comp else u_c

        return step

    def _stepper3(self) -> Callable[[float, float], float]:
        """:meth:`_stepper` for the 1-DOF loop of three gains (a PID), its loops written out: the
        same floating-point operations in the same order, about a sixth off the Python loop's time."""
        theta, frozen, nonnegative = self.theta, self.frozen, self.nonnegative
        a = self.alpha
        b = 1 - a  # ((1 − α) of eq (8), the float the loop computed every sample)
        th, update = self.rls.theta, self.rls.update
        x0, x1, x2 = (f.step for f in self._xi_f)
        e0, e1, e2 = (f.step for f in self._e_f)
        one_minus_m = self._one_minus_m.step
        mu_z, m_u = self._m_u.z, self._m_u.step
        has_mu = bool(mu_z)  # (M's state has a fixed length)
        comp, keep = self._comp, self.history.append

        def step(r: float, y: float) -> float:
            if not frozen:
                v = b * theta[0] + a * th[0]  # (8) with θ̂(k−1)
                theta[0] = v if (v > 0.0 or not nonnegative) else 0.0
                v = b * theta[1] + a * th[1]
                theta[1] = v if (v > 0.0 or not nonnegative) else 0.0
                v = b * theta[2] + a * th[2]
                theta[2] = v if (v > 0.0 or not nonnegative) else 0.0
                w = one_minus_m(y)
                update([x0(w), x1(w), x2(w)], mu_z[0] if has_mu else 0.0)  # (2), (3), (5)–(7)
            e = r - y
            u_c = 0.0 + theta[0] * e0(e)  # u = θᵀφ(z) e
            u_c += theta[1] * e1(e)
            u_c += theta[2] * e2(e)
            m_u(u_c)
            keep(theta.copy())
            return comp(u_c) if comp else u_c

        return step


def period_sse(t: np.ndarray, y: np.ndarray, y_target: np.ndarray, period_s: float) -> np.ndarray:
    """Σ (y − y_target)² over consecutive periods of ``period_s`` (the last one may be partial)."""
    idx = np.floor(t / period_s + 1e-9).astype(int)
    return np.bincount(idx, weights=(y - y_target) ** 2)


class FRITRLS(ReferenceModelMixin, OnlineMethod):
    """Online FRIT-RLS for a 1-DOF controller θᵀφ(z) (``method=frit_rls``).

    Parameters
    ----------
    reference_model : mapping
        M (frit-rls section IV: ZOH of 1/(0.05 s + 1)²).
    gamma, lam, alpha : float
        P(0) = γI, the forgetting factor λ ∈ (0, 1] and the smoothing α ∈ (0, 1] of eq (8).
    nonnegative : bool
        Keep the implemented gains non-negative.
    compensator_a, regressor_a : float, optional
        Fixed dead-zone compensator after the PID; dead-zone-aware regressor d = M D_a(u).
    period_s : float
        Length of the periods over which the SSE between M r and y is reported.

    Notes
    -----
    The same loop with the gains frozen at θ(0) runs beside the online one (same reference and
    noise): its J = Σ (y − M r)² is ``J0``, the online run's is ``J_online``, and validate's ``J`` is
    that of the final gains frozen, so the three are the same formula on the same reference.
    """

    name = "frit_rls"
    #: C_fb = K_P of the 2-DOF form; None for the 1-DOF loop.
    feedback_gain: float | None = None

    def __init__(self, reference_model: Mapping[str, Any], gamma: float = 100.0, lam: float = 0.9995,
                 alpha: float = 1e-4, nonnegative: bool = True, compensator_a: float | None = None,
                 regressor_a: float | None = None, period_s: float = 5.0):
        self.reference_model = reference_model
        self.gamma = checks.positive(gamma, "gamma")  # P(0) = γI
        self.lam = checks.number(lam, "lam", 0, 1, open_low=True)  # forgetting factor λ ∈ (0, 1]
        self.alpha = checks.number(alpha, "alpha", 0, 1, open_low=True)  # smoothing α ∈ (0, 1], eq (8)
        self.nonnegative = bool(nonnegative)
        self.compensator_a = None if not compensator_a else float(compensator_a)
        self.regressor_a = None if not regressor_a else float(regressor_a)
        self.period_s = checks.positive(period_s, "period_s", unit="seconds")

    def tuner(self, controller: LinearController, theta0: np.ndarray, frozen: bool = False) -> OnlineTuner:
        m = self.reference_tf(controller.ts)
        if m.relative_degree < 1:
            raise ConfigError("method.reference_model", "online FRIT needs a strictly proper M (d(k) = M u(k) "
                                                        "may only use past inputs)")
        return OnlineTuner(controller.basis, m, np.asarray(theta0, dtype=float), self.gamma, self.lam, self.alpha,
                           self.nonnegative and self.feedback_gain is None, self.compensator_a, self.regressor_a,
                           self.feedback_gain, frozen)

    def companions(self, controller, theta0):
        return {"frozen": self.tuner(controller, theta0, frozen=True)}

    def loop_controller(self, controller: LinearController, theta: np.ndarray) -> LoopController:
        """The final gains frozen in the loop (validate runs it so)."""
        comp = DeadZoneCompensator(self.compensator_a) if self.compensator_a else None
        return LoopController(controller.tf(theta), compensator=comp)

    def result(self, run: OnlineRun, controller: LinearController) -> TuningResult:
        data = run.data
        gains = np.array(run.tuner.history)
        y_target = self.reference_tf(data.ts).filter(data.r)
        sse = period_sse(data.t, data.y, y_target, self.period_s)
        theta = gains[-1]
        sse_frozen = period_sse(data.t, run.companions["frozen"], y_target, self.period_s)
        metrics = {"online_time_s": run.elapsed_s, "realtime_factor": (data.n * data.ts) / run.elapsed_s,
                   "sse_first_period": float(sse[0]), "sse_last_period": float(sse[-1]), "J_online": float(np.sum(sse)),
                   "J0": float(np.sum(sse_frozen)), "sse_frozen_first_period": float(sse_frozen[0]),
                   "sse_frozen_last_period": float(sse_frozen[-1])}
        series = {"sse_period": sse.tolist(), "sse_period_frozen": sse_frozen.tolist(),
                  **{name: gains[::100, i].tolist() for i, name in enumerate(controller.names)}}
        return TuningResult(method=self.name, controller=controller, theta=theta, names=controller.names,
                            loop=self.loop_controller(controller, theta), cost=float(np.sum(sse)), history=sse,
                            n_evals=data.n, metrics=metrics, criterion="SSE per period",
                            trace=OnlineTrace(gains, sse, self.period_s, sse_frozen),
                            series=series)


class FRITRLS2DOF(FRITRLS):
    """Online FRIT-RLS for the feedforward of a 2-DOF loop (``method=frit_rls_2dof``, section IV).

    Parameters
    ----------
    reference_model, gamma, lam, alpha, compensator_a, regressor_a, period_s
        As for :class:`FRITRLS`.
    feedback_gain : float
        The fixed feedback C_fb = K_P; the tuned controller is the feedforward C_ff = θᵀψ(z).
    """

    name = "frit_rls_2dof"

    def __init__(self, reference_model: Mapping[str, Any], gamma: float = 100.0, lam: float = 0.9995,
                 alpha: float = 1e-4, compensator_a: float | None = None, regressor_a: float | None = None,
                 period_s: float = 5.0, feedback_gain: float = 2.0):
        super().__init__(reference_model, gamma, lam, alpha, False, compensator_a, regressor_a, period_s)
        self.feedback_gain = float(feedback_gain)

    def loop_controller(self, controller, theta):
        """u = C_ff(θ) r + K_P (M r − y): C_r = C_ff(θ) + K_P M, C_y = K_P."""
        m = self.reference_tf(controller.ts)
        c_ff = controller.tf(theta)
        num = np.polyadd(np.convolve(c_ff.b, m.a)[::-1], self.feedback_gain * np.convolve(m.b, c_ff.a)[::-1])[::-1]
        c_r = DiscreteTF(num, np.convolve(c_ff.a, m.a), controller.ts)
        comp = DeadZoneCompensator(self.compensator_a) if self.compensator_a else None
        return LoopController(DiscreteTF.gain(self.feedback_gain, controller.ts), reference=c_r, compensator=comp)

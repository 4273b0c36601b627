"""The M-VRFT-D tune stage written the direct way, one candidate at a time: the reference the
benchmark's batched stage is measured against (``ddtune-bench --only mvrft_d``).

Eq (2) of the M-VRFT-D paper (Section 4), for one candidate x = [θᵀ, a]ᵀ:

    J_MVD(x) = (1/N) Σ (C⁻¹(z, θ) D_a(u₀(k)) − ē(k))²,

written as a user writes it first: the dead zone D_a with NumPy, C⁻¹(z, θ) by
:func:`scipy.signal.lfilter` (den / num of the controller), the stability of C⁻¹ from the roots of
C's numerator, and CMA-ES driving it through ``cma``'s own loop (:meth:`cma.CMAEvolutionStrategy.optimize`),
one call of the cost per candidate, with ``cma``'s own bound handling on the box normalised to
[0, 1]ⁿ. It shares nothing with :mod:`methods.mvrft` but the signals u₀ and ē and the finite
penalty, so that it is also an independent computation of the batched cost
(``tests/test_usm_mvrft.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from scipy import signal

from methods.core.problem import PENALTY  # (a candidate whose C⁻¹ is unstable: the batched stage's penalty)

if TYPE_CHECKING:
    from methods.core.controllers import LinearController
    from methods.core.experiment import Experiment
    from methods.mvrft import ModifiedVRFTD


def mvrft_d_cost(u0: np.ndarray, e_bar: np.ndarray, controller: LinearController) -> Callable[[np.ndarray], float]:
    """J_MVD(x) of eq (2) for one candidate x = [θ, a], on the criterion's signals u₀ and ē."""
    n = controller.n_params

    def cost(x: np.ndarray) -> float:
        theta, a = np.asarray(x[:n], dtype=float), float(x[n])
        tf = controller.tf(theta)  # C(z, θ) = B(z⁻¹) / A(z⁻¹)
        b = np.trim_zeros(np.asarray(tf.b, dtype=float), "b")
        if b.size == 0 or b[0] == 0 or np.any(np.abs(np.roots(b)) >= 1.0):
            return PENALTY  # C⁻¹ = A / B is unstable
        w = np.sign(u0) * np.maximum(np.abs(u0) - a, 0.0)  # D_a(u₀)
        e_hat = signal.lfilter(tf.a, b, w)  # C⁻¹(z, θ) D_a(u₀)
        j = float(np.mean((e_hat - e_bar) ** 2))
        return j if np.isfinite(j) else PENALTY

    return cost


def cmaes_per_candidate(cost: Callable[[np.ndarray], float], x0: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                        sigma0: float = 0.3, max_iter: int = 500, seed: int = 1) -> tuple[np.ndarray, float, int]:
    """CMA-ES on ``cost`` over the box [lb, ub], one candidate per call: (x, J, evaluations)."""
    from methods.optim.cmaes import import_cma

    cma = import_cma()  # (as the batched stage imports it: without matplotlib)

    width = ub - lb
    es = cma.CMAEvolutionStrategy(((x0 - lb) / width).tolist(), sigma0,
                                  {"bounds": [0.0, 1.0], "seed": seed, "maxiter": max_iter, "tolfun": 1e-11,
                                   "tolx": 1e-11, "verbose": -9, "verb_disp": 0, "verb_log": 0})
    es.optimize(lambda z: cost(lb + width * np.asarray(z)))
    z = np.asarray(es.result.xbest)
    return lb + width * z, float(es.result.fbest), int(es.result.evaluations)


def tune(method: ModifiedVRFTD, data: Experiment, controller: LinearController,
         theta0: np.ndarray) -> tuple[np.ndarray, float, int]:
    """The tune stage of ``method`` one candidate at a time: its signals and box, then
    :func:`cmaes_per_candidate` from x0 = [θ0, a0]: (x, J, evaluations)."""
    sig, box = method.signals(data, controller), method.resolve_bounds(controller)
    x0 = np.append(np.asarray(theta0, dtype=float), method.a0)
    return cmaes_per_candidate(mvrft_d_cost(sig.u, sig.e_bar, controller), x0, box.lb, box.ub)

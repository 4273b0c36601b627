"""Modified VRFT (control-error criterion) and its dead-zone-compensated form (the M-VRFT-D paper).

Section 2, the modified VRFT (``method=mvrft``):

    J_MV(θ) = (1/N) Σ (e₀(θ, k) − ē(k))²,   e₀(θ) = C⁻¹(z, θ) u₀,   ē = r̄ − y₀,   r̄ = M⁻¹ y₀.

Section 4, eq (2), with dead-zone compensation (``method=mvrft_d``), x = [θᵀ, a]ᵀ:

    J_MVD(x) = (1/N) Σ (C⁻¹(z, θ) D_a(u₀(k)) − ē(k))²;

the tuned controller is the PID followed by the compensator D̂_a. Section 4's standard criterion
with the compensator (``method=vrft_d``), which the paper shows does not work because D̂_a never
outputs values in [−a, a]:

    J_VD(x) = (1/N) Σ (u₀(k) − D̂_a(C(z, θ) ē(k)))².

All three are non-convex and minimised by a population optimiser (CMA-ES in the paper) on a batch
cost: one call evaluates a whole population. A candidate whose C⁻¹ is unstable (zeros of C outside
the unit circle) gets a finite penalty. The optional data filter F of section 3 (``method.filter``)
is applied to u₀ (after the dead zone) and y₀ before r̄ is formed: ``m`` (F = M) turns ē into
(1 − M) y₀, which removes M⁻¹'s amplification of encoder noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from methods.core.deadzone import compensate
from methods.core.errors import ConfigError, DataError
from methods.core.problem import PENALTY
from methods.core.reference import ReferenceModel
from methods.core.transfer import DiscreteTF, tf_from_config
from methods.criterion import CriterionMethod, Signals


class _VirtualErrorCriterion(CriterionMethod):
    """The criteria on the virtual error ē = r̄ − y₀, with the data filter F of section 3."""

    def __init__(self, reference_model: Mapping[str, Any], filter: Any = "none",
                 bounds: Mapping[str, Any] | None = None,
                 a0: float = 10.0, a_bounds: Any = (0.0, 90.0)):
        super().__init__(reference_model, bounds, a0, a_bounds)
        self.filter = filter

    def data_filter(self, m: ReferenceModel, ts: float) -> DiscreteTF | None:
        spec = self.filter
        if spec is None or spec == "none":
            return None
        if spec == "m":
            return m.tf
        if isinstance(spec, Mapping):
            return tf_from_config(spec, ts, key="method.filter")
        raise ConfigError("method.filter", f"expected none, m or a transfer function {{num, den}}, got {spec!r}")

    def signals(self, data, controller) -> Signals:
        """u₀ and ē on the grid of r̄ (see :mod:`methods.core.reference`), with the filter F.

        With F = M (``filter: m``) r̄ = M⁻¹ M y₀ = y₀ and ē = (1 − M) y₀: the filter cancels M⁻¹,
        which is never formed, so any stable M will do.
        """
        m = self.reference(data.ts)
        f = self.data_filter(m, data.ts)
        y = data.y if f is None else f.filter(data.y)
        if self.filter == "m":
            r_bar = m.align(data.y, inverse=False)
            e_bar = m.align(m.tf.one_minus().filter(data.y), inverse=False)
            u, y_al = m.align(data.u, inverse=False), m.align(y, inverse=False)
        else:
            r_bar = m.virtual_reference(y, cancelled_by="method.filter=m (F = M)")
            e_bar = r_bar - m.align(y)
            u, y_al = m.align(data.u), m.align(y)
        if r_bar.size <= controller.n_params + 1:
            raise DataError("data", f"{data.n} samples are too few for {controller.n_params} parameters")
        if not np.any(np.abs(data.u) > 0):
            raise DataError(data.meta.get("source", "data"), "the input u is identically zero: nothing to tune from")
        return Signals(m=m, f=f, u=u, y=y_al, e_bar=e_bar, r_bar=r_bar)


class ModifiedVRFT(_VirtualErrorCriterion):
    """M-VRFT: minimise J_MV(θ) = mean((C⁻¹(θ) u₀ − ē)²) (section 2).

    Parameters
    ----------
    reference_model : mapping
        M as a transfer function (see :mod:`methods.core.reference`).
    filter : {"none", "m"} or mapping
        The data filter F applied to u₀ and y₀.
    bounds : mapping
        ``{lb, ub}`` on the parameters θ; None: the controller's gain box (``controller.bounds``).
    """

    name = "mvrft"
    criterion = "J_MV = mean((C^-1 u0 - e_bar)^2)"

    def __init__(self, reference_model: Mapping[str, Any], filter: Any = "none",
                 bounds: Mapping[str, Any] | None = None):
        super().__init__(reference_model, filter, bounds)

    def batch_cost(self, sig, controller):
        u, e_bar, f = sig.u, sig.e_bar, sig.f
        if f is not None and not self.dead_zone:
            u, f = f.filter(u), None  # the filtered input is the same for every candidate

        def cost(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            e_hat, ok = self.inverse_of_input(x, u, controller, f)  # ê = C⁻¹(θ) D_a(u₀)
            with np.errstate(all="ignore"):
                j = np.mean((e_hat - e_bar) ** 2, axis=1)
            return np.where(ok & np.isfinite(j), j, PENALTY)

        return cost


class ModifiedVRFTD(ModifiedVRFT):
    """M-VRFT-D: minimise J_MVD([θ, a]) of eq (2); the tuned loop carries the compensator D̂_a.

    Parameters
    ----------
    reference_model, filter
        As for :class:`ModifiedVRFT`.
    bounds : mapping
        ``{lb, ub}`` on x = [θ, a]; None: the controller's gain box with ``a_bounds`` for a.
    a0 : float
        Initial dead-zone estimate (degrees).
    a_bounds : [lo, hi]
        Bounds on a used with the controller's gain box when ``bounds`` is None.
    """

    name = "mvrft_d"
    dead_zone = True
    criterion = "J_MVD = mean((C^-1 D_a(u0) - e_bar)^2)"

    def __init__(self, reference_model: Mapping[str, Any], filter: Any = "none",
                 bounds: Mapping[str, Any] | None = None, a0: float = 10.0, a_bounds: Any = (0.0, 90.0)):
        _VirtualErrorCriterion.__init__(self, reference_model, filter, bounds, a0, a_bounds)


class VRFTD(_VirtualErrorCriterion):
    """VRFT with dead-zone compensation, J_VD([θ, a]) = mean((u₀ − D̂_a(C(θ) ē))²) (section 4)."""

    name = "vrft_d"
    dead_zone = True
    criterion = "J_VD = mean((u0 - D^_a(C e_bar))^2)"

    def batch_cost(self, sig, controller):
        u, e_bar, f = sig.u, sig.e_bar, sig.f
        target = u if f is None else f.filter(u)
        phi = controller.regressors(e_bar)  # (N, n): C(θ) ē = Φ θ for every θ at once
        n_theta = controller.n_params

        def cost(x: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(x)
            c_e = x[:, :n_theta] @ phi.T  # (P, N)
            u_hat = compensate(c_e, x[:, n_theta:n_theta + 1])
            if f is not None:
                u_hat = f.filter(u_hat, axis=-1)
            return np.mean((target[None, :] - u_hat) ** 2, axis=1)

        return cost

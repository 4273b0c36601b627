"""Reference models M(z) and the virtual reference r̄ = M⁻¹(z) y.

M is given in config as a transfer function (``method.reference_model``) and discretised at the data's
sampling time. Its inverse is computed exactly for any relative degree d (biproper included): with
M = z⁻ᵈ B̃(z⁻¹)/A(z⁻¹), b̃₀ ≠ 0, the relation y(k) = M r̄(k) reads A(q⁻¹) y(k + d) = B̃(q⁻¹) r̄(k), so

    r̄(k) = [A/B̃](q⁻¹) y(k + d),   k = −d … N − 1 − d.

The first d values are r̄ *before* time 0: they are zero only when y(0 … d−1) = 0, i.e. when the plant's
delay is at least d. Dropping them (as peer libraries do) leaves the regression with inconsistent
initial conditions, so the methods work on the grid k = −d … N − 1 − d with the plant at rest before
time 0 (u = y = 0 there, :meth:`ReferenceModel.align`); the last d samples of y are unknowable.
A zero of M on or outside the unit circle makes M⁻¹ unstable: inverting it is refused, or (``inverse:
noncausal``) the outside factor is inverted by filtering backwards in time, which is stable and exact
up to end effects over the last few samples (p more samples are lost, p the number of such zeros).
Such an M is accepted all the same: a data filter that cancels M⁻¹ (VRFT's L = M(1 − M), the
M-VRFT filter F = M) never forms the inverse, and FRIT never needs it. The error comes only where an
unstable inverse would really be applied (:meth:`ReferenceModel.check_invertible`).

>>> import numpy as np
>>> m = ReferenceModel(DiscreteTF.from_z([0.2], [1, -0.8], ts=0.01))
>>> y = m.tf.filter(np.arange(6.0))
>>> np.allclose(m.virtual_reference(y), [0, 0, 1, 2, 3, 4])   # r̄(-1), r̄(0), ...
True
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from methods.core.errors import ConfigError
from methods.core.transfer import DiscreteTF, tf_from_config


@dataclass(frozen=True, eq=False)
class ReferenceModel:
    """A stable reference model with its inverse.

    Parameters
    ----------
    tf : DiscreteTF
        M(z).
    inverse : {"causal", "noncausal"}
        How to invert M when it has zeros outside the unit circle: ``causal`` refuses such an M.
    key : str
        Config key of the model, for error messages.
    """

    tf: DiscreteTF
    inverse: str = "causal"
    key: str = "method.reference_model"

    def __post_init__(self) -> None:
        if self.inverse not in ("causal", "noncausal"):
            raise ConfigError(f"{self.key}.inverse", f"expected causal or noncausal, got {self.inverse!r}")
        if not self.tf.is_stable():
            poles = np.round(self.tf.poles, 6).tolist()
            raise ConfigError(self.key, f"reference model M(z) is not stable: poles {poles}")
        if not np.any(self.tf.b):
            raise ConfigError(self.key, "reference model is zero")

    def check_invertible(self, cancelled_by: str = "") -> None:
        """Refuse to form M⁻¹ when it is unstable or does not exist (``cancelled_by``: the data filter
        that would avoid the inverse, named in the error)."""
        z = self.tf.zeros
        hint = f"; {cancelled_by} cancels M^-1 and needs no inverse" if cancelled_by else ""
        on_circle = z[np.abs(np.abs(z) - 1.0) < 1e-9]
        if on_circle.size:
            raise ConfigError(self.key, f"M(z) has zeros on the unit circle {np.round(on_circle, 6).tolist()}: "
                                        f"its inverse does not exist as a stable filter{hint}")
        outside = z[np.abs(z) > 1.0]
        if outside.size and self.inverse == "causal":
            raise ConfigError(self.key, f"M(z) has zeros outside the unit circle {np.round(outside, 6).tolist()}, "
                                        f"so M^-1 is unstable; set {self.key}.inverse=noncausal for a stable "
                                        f"non-causal inverse{hint}")

    @classmethod
    def from_config(cls, spec: Mapping[str, Any] | DiscreteTF, ts: float,
                    key: str = "method.reference_model") -> ReferenceModel:
        tf = tf_from_config(spec, ts, key=key)
        inverse = spec.get("inverse", "causal") if isinstance(spec, Mapping) else "causal"
        return cls(tf, inverse=inverse or "causal", key=key)

    @property
    def delay(self) -> int:
        """The relative degree d of M: how far r̄'s grid starts before time 0."""
        return self.tf.relative_degree

    @property
    def lost_samples(self) -> int:
        """Trailing samples of the data the inverse cannot use (d, plus outside zeros if non-causal)."""
        return self.delay + self._outside_zeros().size

    def _outside_zeros(self) -> np.ndarray:
        z = self.tf.zeros
        return z[np.abs(z) > 1.0] if self.inverse == "noncausal" else np.array([])

    def virtual_reference(self, y: np.ndarray, cancelled_by: str = "") -> np.ndarray:
        """r̄ with M r̄ = y on the grid k = −d … N − 1 − d − p (vectorised over leading axes).

        Its length is N − p (p = 0 unless non-causal with outside zeros). Pair it with
        :meth:`align` of u and y. Refused (:meth:`check_invertible`) where M⁻¹ is unstable.
        """
        self.check_invertible(cancelled_by)
        y = np.asarray(y, dtype=float)
        d = self.delay
        b_tilde = self.tf.b[d:]
        a = self.tf.a
        outside = self._outside_zeros()
        if outside.size == 0:
            # w(j) = [A/B̃] y(j) for j = 0 … N−1 is r̄(j − d): the record is kept whole.
            return signal.lfilter(a, b_tilde, y, axis=-1)
        # B̃(z⁻¹) = g · Π_in(1 − c z⁻¹) · Π_out(1 − c z⁻¹); Π_out(1 − c z⁻¹) = Π(−c) z⁻ᵖ Π(1 − z/c).
        zin = self.tf.zeros[np.abs(self.tf.zeros) < 1.0]
        gain = b_tilde[0]
        b_in = gain * np.real(np.poly(zin)) if zin.size else np.array([gain])
        causal = signal.lfilter(a, b_in, y, axis=-1)
        p = outside.size
        scale = np.real(np.prod(-outside))
        back = np.real(np.poly(1.0 / outside))
        v = signal.lfilter([1.0], back, causal[..., ::-1], axis=-1)[..., ::-1] / scale
        return v[..., p:]

    def align(self, x: np.ndarray, inverse: bool = True) -> np.ndarray:
        """``x`` on the grid of :meth:`virtual_reference`: d zeros (rest before time 0), then x(0 … N−1−d−p).

        ``inverse=False``: the grid of a computation that cancels M⁻¹ (only the d samples are lost).
        """
        x = np.asarray(x, dtype=float)
        d, lost = self.delay, (self.lost_samples if inverse else self.delay)
        pad = [(0, 0)] * (x.ndim - 1) + [(d, 0)]
        return np.pad(x[..., : x.shape[-1] - lost], pad)

    def ideal_controller(self, plant: DiscreteTF) -> DiscreteTF:
        """C_d = M / (G (1 − M)), the controller that makes the loop equal M (for tests and checks)."""
        one_minus = self.tf.one_minus()
        num = np.convolve(self.tf.b, plant.a)
        den = np.convolve(plant.b, one_minus.b)
        # remove common leading zeros (delays) so the result is causal when it can be
        lead = min(_lead(num), _lead(den))
        return DiscreteTF(num[lead:], den[lead:], self.tf.ts)


def _lead(p: np.ndarray) -> int:
    nz = np.flatnonzero(np.abs(p) > 1e-14)
    return int(nz[0]) if nz.size else 0

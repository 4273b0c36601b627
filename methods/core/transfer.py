"""Discrete transfer functions in the form the methods filter data with.

Config files give transfer functions as ``{num: [...], den: [...]}`` in descending powers of s, or
with ``ts`` in descending powers of z (python-control's convention). :func:`tf_from_config` turns
either into a :class:`DiscreteTF`: SciPy discretises it (ZOH by default; see :func:`discretise`), and the
result is stored as polynomials in ascending powers of z⁻¹ (``b``, ``a`` with ``a[0] = 1``), the form
:func:`scipy.signal.lfilter` filters with, vectorised over the leading axes of the data.

>>> import numpy as np
>>> m = DiscreteTF.from_z([0.2], [1.0, -0.8], ts=0.01)
>>> m.relative_degree
1
>>> np.round(m.filter(np.ones(3)), 3).tolist()
[0.0, 0.2, 0.36]
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from methods.core.errors import ConfigError

_DISCRETISATIONS = ("zoh", "foh", "tustin", "bilinear", "euler", "backward_diff", "impulse", "matched")


def _trim(p: np.ndarray) -> np.ndarray:
    """Drop leading zeros of a coefficient vector (keep at least one entry)."""
    nz = np.flatnonzero(np.abs(p) > 0)
    return p[nz[0]:] if nz.size else p[-1:]


def _trim_tail(p: np.ndarray) -> np.ndarray:
    """Drop trailing zeros of a polynomial in ascending powers of z⁻¹ (keep at least one entry)."""
    nz = np.flatnonzero(p)
    return p[: nz[-1] + 1] if nz.size else p[:1]


def coefficients(values: Any, key: str) -> np.ndarray:
    """Validate a coefficient list from config and return it as a float array.

    Raises
    ------
    ConfigError
        If the list is empty, not numeric, or not finite.
    """
    if values is None or isinstance(values, (str, bytes)) or np.ndim(values) == 0:
        raise ConfigError(key, f"expected a list of numbers, got {values!r}")
    try:
        arr = np.asarray(list(values), dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, f"expected a list of numbers, got {list(values)!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError(key, "expected a non-empty flat list of numbers")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(key, f"coefficients must be finite, got {arr.tolist()}")
    if not np.any(arr):
        raise ConfigError(key, "coefficients are all zero")
    return arr


@dataclass(frozen=True, eq=False)
class DiscreteTF:
    """A SISO discrete transfer function B(z⁻¹)/A(z⁻¹) with ``a[0] == 1``.

    Parameters
    ----------
    b, a : ndarray
        Numerator and denominator in ascending powers of z⁻¹.
    ts : float
        Sampling time in seconds.
    """

    b: np.ndarray
    a: np.ndarray
    ts: float

    def __post_init__(self) -> None:
        b = np.atleast_1d(np.asarray(self.b, dtype=float))
        a = np.atleast_1d(np.asarray(self.a, dtype=float))
        if a[0] == 0:
            raise ValueError("the z^0 coefficient of the denominator must be non-zero (non-causal system)")
        b, a = _trim_tail(b / a[0]), _trim_tail(a / a[0])  # z⁻ᵏ terms with zero coefficients are no terms
        b.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "a", a)

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_z(cls, num: Any, den: Any, ts: float) -> DiscreteTF:
        """Build from polynomials in descending powers of z (python-control's convention)."""
        num = _trim(np.asarray(num, dtype=float))
        den = _trim(np.asarray(den, dtype=float))
        if num.size > den.size:
            raise ValueError("improper transfer function: degree of num exceeds degree of den")
        b = np.concatenate([np.zeros(den.size - num.size), num])
        return cls(b, den, ts)

    @classmethod
    def from_control(cls, sys: Any) -> DiscreteTF:
        """Build from a discrete python-control ``TransferFunction``."""
        num, den = sys.num[0][0], sys.den[0][0]
        return cls.from_z(num, den, float(sys.dt))

    @classmethod
    def gain(cls, k: float, ts: float) -> DiscreteTF:
        return cls(np.array([float(k)]), np.array([1.0]), ts)

    @classmethod
    def delay(cls, d: int, ts: float) -> DiscreteTF:
        """The pure delay z⁻ᵈ."""
        b = np.zeros(d + 1)
        b[d] = 1.0
        return cls(b, np.array([1.0]), ts)

    # -- properties -----------------------------------------------------------------------
    @property
    def num_z(self) -> np.ndarray:
        """Numerator in descending powers of z (same degree as :attr:`den_z`)."""
        n = max(self.a.size, self.b.size)
        return _trim(np.pad(self.b, (0, n - self.b.size)))

    @property
    def den_z(self) -> np.ndarray:
        n = max(self.a.size, self.b.size)
        return _trim(np.pad(self.a, (0, n - self.a.size)))

    @property
    def relative_degree(self) -> int:
        """Number of leading zero coefficients of ``b`` (the delay in samples)."""
        nz = np.flatnonzero(np.abs(self.b) > 1e-14 * max(1.0, np.abs(self.b).max()))
        return int(nz[0]) if nz.size else 0

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den_z) if self.den_z.size > 1 else np.array([])

    @property
    def zeros(self) -> np.ndarray:
        return np.roots(self.num_z) if self.num_z.size > 1 else np.array([])

    def is_stable(self, margin: float = 0.0) -> bool:
        """True if every pole lies strictly inside the circle of radius ``1 - margin``."""
        p = self.poles
        return bool(np.all(np.abs(p) < 1.0 - margin)) if p.size else True

    def dcgain(self) -> float:
        a1 = float(np.sum(self.a))
        return float(np.sum(self.b)) / a1 if a1 != 0 else float(np.inf)

    # -- algebra ----------------------------------------------------------------------------
    def __mul__(self, other: DiscreteTF | float) -> DiscreteTF:
        if isinstance(other, DiscreteTF):
            return DiscreteTF(np.convolve(self.b, other.b), np.convolve(self.a, other.a), self.ts)
        return DiscreteTF(self.b * float(other), self.a, self.ts)

    __rmul__ = __mul__

    def one_minus(self) -> DiscreteTF:
        """1 − self, on the same denominator."""
        n = max(self.a.size, self.b.size)
        b = np.pad(self.a, (0, n - self.a.size)) - np.pad(self.b, (0, n - self.b.size))
        return DiscreteTF(b, self.a, self.ts)

    # -- use -------------------------------------------------------------------------------
    def filter(self, x: np.ndarray, axis: int = -1) -> np.ndarray:
        """Filter ``x`` from rest along ``axis`` (vectorised over all other axes)."""
        return signal.lfilter(self.b, self.a, x, axis=axis)

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """Frequency response at angular frequencies ``omega`` (rad/s)."""
        zi = np.exp(-1j * np.asarray(omega) * self.ts)
        return np.polyval(self.b[::-1], zi) / np.polyval(self.a[::-1], zi)

    def to_control(self) -> Any:
        import control

        return control.tf(self.num_z, self.den_z, self.ts)

    def to_dict(self) -> dict:
        """Plain-Python form for JSON: both coefficient conventions and the sampling time."""
        return {
            "num": [float(v) for v in self.num_z],
            "den": [float(v) for v in self.den_z],
            "ts": float(self.ts),
            "b_zinv": [float(v) for v in self.b],
            "a_zinv": [float(v) for v in self.a],
        }

    def __repr__(self) -> str:
        return f"DiscreteTF(num={self.num_z.tolist()}, den={self.den_z.tolist()}, ts={self.ts})"


class FilterState:
    """A :class:`DiscreteTF` evaluated one sample at a time (direct form II transposed).

    For a strictly proper filter (``b[0] == 0``) :attr:`output` is available before the input
    of the sample is known, as a plant's measurement is.
    """

    def __init__(self, tf: DiscreteTF):
        n = max(tf.a.size, tf.b.size)
        self.b = np.pad(tf.b, (0, n - tf.b.size)).tolist()
        self.a = np.pad(tf.a, (0, n - tf.a.size)).tolist()
        self.reset()

    def reset(self) -> None:
        self.z = [0.0] * (len(self.b) - 1)
        # the orders of the controllers and reference models (0, 1, 2) stepped by closures over
        # their coefficients and state: a third of the general loop's time, with the same floats
        b, a, z = self.b, self.a, self.z
        if len(z) == 0:  # a pure gain: no state to keep
            b0 = b[0]
            self.step = lambda x: b0 * x  # type: ignore[method-assign]
        elif len(z) == 1:
            b0, b1, a1 = b[0], b[1], a[1]

            def first(x: float) -> float:
                y = b0 * x + z[0]
                z[0] = b1 * x - a1 * y
                return y

            self.step = first  # type: ignore[method-assign]
        elif len(z) == 2:
            b0, b1, b2, a1, a2 = b[0], b[1], b[2], a[1], a[2]

            def second(x: float) -> float:
                y = b0 * x + z[0]
                z[0] = b1 * x - a1 * y + z[1]
                z[1] = b2 * x - a2 * y
                return y

            self.step = second  # type: ignore[method-assign]

    @property
    def output(self) -> float:
        """The output of the next sample due to the state alone (the whole output if ``b[0] == 0``)."""
        return self.z[0] if self.z else 0.0

    def step(self, x: float) -> float:
        """Feed one input sample and return the output of this sample."""
        b, a, z = self.b, self.a, self.z
        y = b[0] * x + (z[0] if z else 0.0)
        last = len(z) - 1
        for i in range(last):
            z[i] = b[i + 1] * x - a[i + 1] * y + z[i + 1]
        if last >= 0:
            z[last] = b[last + 1] * x - a[last + 1] * y
        return y


def discretise(num: np.ndarray, den: np.ndarray, ts: float, method: str = "zoh") -> DiscreteTF:
    """Discretise the continuous ``num(s)/den(s)`` at ``ts``.

    :func:`scipy.signal.cont2discrete` samples it (python-control's ``sample_system`` calls the same
    function, so the coefficients are python-control's to the last bit); the matched pole-zero
    mapping, which SciPy lacks, is python-control's own."""
    if method not in _DISCRETISATIONS:
        raise ConfigError("discretisation", f"unknown method {method!r}; choose one of {', '.join(_DISCRETISATIONS)}")
    num, den = _trim(np.asarray(num, dtype=float)), _trim(np.asarray(den, dtype=float))
    if method == "matched":
        import control

        return DiscreteTF.from_control(control.sample_system(control.tf(num, den), ts, method=method))
    numd, dend, _ = signal.cont2discrete((num, den), ts, method=method)
    return DiscreteTF.from_z(numd[0], dend, ts)


def realise(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of ``num/den`` (descending powers of s or z) in controllable canonical form,
    :func:`scipy.signal.tf2ss` (python-control's realisation without slycot); a pure gain has no
    state."""
    num, den = _trim(np.asarray(num, dtype=float)), _trim(np.asarray(den, dtype=float))
    if den.size == 1:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[-1] / den[0]]])
    a, b, c, d = signal.tf2ss(num, den)
    return a, b, c, d


def sample_state_space(abcd: tuple[np.ndarray, ...], ts: float, method: str = "zoh") -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of a continuous state-space model sampled at ``ts`` (matrix exponential for ZOH)."""
    a, b, c, d, _ = signal.cont2discrete(tuple(abcd), ts, method=method)
    return a, b, c, d


def tf_from_config(spec: Mapping[str, Any] | DiscreteTF, ts: float, key: str = "",
                   discretisation: str | None = None) -> DiscreteTF:
    """Build a :class:`DiscreteTF` at sampling time ``ts`` from a config mapping.

    Parameters
    ----------
    spec : mapping
        ``{num, den}`` in descending powers of s, or ``{num, den, ts}`` in descending powers of z.
        An optional ``discretisation`` entry overrides the ``discretisation`` argument.
    ts : float
        The sampling time the result must have.
    key : str
        The config key of ``spec``, used in error messages.
    discretisation : str, optional
        Discretisation of a continuous spec (default ``zoh``).

    Raises
    ------
    ConfigError
        Naming ``key.num``, ``key.den`` or ``key.ts`` when a value cannot be used.
    """
    if isinstance(spec, DiscreteTF):
        return spec
    sub = (lambda k: f"{key}.{k}" if key else k)
    if not isinstance(spec, Mapping) or "num" not in spec or "den" not in spec:
        raise ConfigError(key, f"expected a transfer function {{num: [...], den: [...]}}, got {spec!r}")
    num = coefficients(spec["num"], sub("num"))
    den = coefficients(spec["den"], sub("den"))
    if den[np.flatnonzero(den)[0]:].size < _trim(num).size:
        raise ConfigError(sub("num"), "improper transfer function: degree of num exceeds degree of den")
    method = spec.get("discretisation") or discretisation or "zoh"
    tf_ts = spec.get("ts")
    if tf_ts is None:
        try:
            return discretise(num, den, ts, method)
        except ConfigError as err:
            raise err.within(key) from None
    try:
        tf_ts = float(tf_ts)
    except (TypeError, ValueError):
        raise ConfigError(sub("ts"), f"expected a sampling time in seconds, got {tf_ts!r}") from None
    if not tf_ts > 0:
        raise ConfigError(sub("ts"), f"sampling time must be positive, got {tf_ts}")
    if not np.isclose(tf_ts, ts, rtol=1e-9, atol=0):
        raise ConfigError(sub("ts"), f"discrete transfer function has ts={tf_ts} but the loop runs at ts={ts}")
    return DiscreteTF.from_z(num, den, ts)

"""Controllers linear in their parameters: C(z, θ) = Σᵢ θᵢ βᵢ(z).

A :class:`LinearController` is a basis of discrete transfer functions βᵢ with a name per parameter.
Presets give the PID of each paper in its own discretisation:

* :func:`pid` with ``form="velocity"``: the M-VRFT-D paper, section 4,
  C = [K_P(1 − z⁻¹) + K_I + K_D(1 − z⁻¹)²] / (1 − z⁻¹), gains in discrete units;
* ``form="filtered"``: the FRIT-RLS paper, section II, θᵀφ(z) with
  φ the discretisation of [1, 1/s, s/(τs + 1)];
* ``form="backward"``: the V-Tiger paper, eq (23), K(s) = K_p + K_i/s + K_d s with
  s = (1 − z⁻¹)/t_s.

>>> import numpy as np
>>> c = pid(ts=0.01, form="backward")
>>> c.names
('KP', 'KI', 'KD')
>>> tf = c.tf([0.6, 0.382, 0.2356])
>>> np.round(tf.b, 4).tolist()
[24.1638, -47.72, 23.56]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from methods.core import checks
from methods.core.bounds import Bounds
from methods.core.errors import ConfigError
from methods.core.transfer import DiscreteTF, discretise, tf_from_config


@dataclass(frozen=True, eq=False)
class LinearController:
    """C(z, θ) = Σ θᵢ βᵢ(z) over a basis of discrete transfer functions.

    Parameters
    ----------
    basis : tuple of DiscreteTF
        The basis functions βᵢ(z), all at the same sampling time.
    names : tuple of str
        One name per parameter, as they appear in ``summary.json``.
    kind : str
        Name of the parameterisation (``pid_velocity``, ``fir``, ...).
    bounds : Bounds, optional
        The gain box of this controller (``controller.bounds``); a method's own ``method.bounds``
        take precedence.
    """

    basis: tuple[DiscreteTF, ...]
    names: tuple[str, ...]
    kind: str = "basis"
    bounds: Bounds | None = None

    def __post_init__(self) -> None:
        if len(self.basis) == 0:
            raise ConfigError("basis", "the controller needs at least one basis function")
        if len(self.names) != len(self.basis):
            raise ConfigError("names", f"{len(self.names)} names for {len(self.basis)} basis functions")
        if len(set(self.names)) != len(self.names):
            raise ConfigError("names", f"parameter names must be distinct, got {list(self.names)}")
        ts = {b.ts for b in self.basis}
        if len(ts) != 1:
            raise ConfigError("basis", f"basis functions have different sampling times {sorted(ts)}")
        den, nums = _common_denominator(self.basis)
        den.setflags(write=False)
        nums.setflags(write=False)
        object.__setattr__(self, "_den", den)
        object.__setattr__(self, "_nums", nums)

    @property
    def ts(self) -> float:
        return self.basis[0].ts

    @property
    def n_params(self) -> int:
        return len(self.basis)

    @property
    def denominator(self) -> np.ndarray:
        """Common denominator A(z⁻¹) of the basis (ascending powers of z⁻¹, A[0] = 1)."""
        return self._den  # type: ignore[attr-defined]

    @property
    def numerator_matrix(self) -> np.ndarray:
        """Matrix Nᵀ with C(z, θ) = (θ @ N)(z⁻¹) / A(z⁻¹); shape (n_params, len)."""
        return self._nums  # type: ignore[attr-defined]

    def numerators(self, theta: np.ndarray) -> np.ndarray:
        """Numerators of C for one θ (shape (n,)) or a population (shape (P, n))."""
        return np.asarray(theta, dtype=float) @ self.numerator_matrix

    def tf(self, theta: ArrayLike) -> DiscreteTF:
        """The controller C(z, θ) as one transfer function."""
        return DiscreteTF(self.numerators(self.check_theta(theta)), self.denominator, self.ts)

    def regressors(self, e: np.ndarray) -> np.ndarray:
        """βᵢ(z) e(k) for every basis function: shape (N, n_params), from rest."""
        return np.stack([b.filter(e) for b in self.basis], axis=-1)

    def check_theta(self, theta: ArrayLike | Mapping[str, float], key: str = "theta") -> np.ndarray:
        """Return θ as an array, from a list or a name→value mapping, checking its length and names."""
        return gains_vector(theta, self.names, key)

    def named(self, theta: ArrayLike) -> dict[str, float]:
        """θ as a name → value map."""
        return {k: float(v) for k, v in zip(self.names, np.asarray(theta, dtype=float), strict=True)}

    def to_dict(self, theta: ArrayLike) -> dict[str, Any]:
        """JSON form of the tuned controller: gains, basis and the resulting transfer function."""
        return {
            "kind": self.kind,
            "params": self.named(theta),
            "transfer_function": self.tf(theta).to_dict(),
            "basis": [b.to_dict() for b in self.basis],
        }


def gains_vector(theta: ArrayLike | Mapping[str, float], names: Sequence[str], key: str = "theta") -> np.ndarray:
    """θ as an array in the order of ``names``, from a list or a name→value mapping, refusing
    unknown, missing or non-finite gains and a wrong length (errors naming ``key``)."""
    if isinstance(theta, Mapping):
        unknown = [k for k in theta if k not in names]
        missing = [k for k in names if k not in theta]
        if unknown or missing:
            raise ConfigError(key, f"expected gains {list(names)}; "
                                   + (f"unknown {unknown} " if unknown else "")
                                   + (f"missing {missing}" if missing else ""))
        theta = [theta[k] for k in names]
    try:
        arr = np.asarray(theta, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, f"expected {len(names)} numbers, got {theta!r}") from None
    if arr.shape != (len(names),):
        raise ConfigError(key, f"expected {len(names)} values ({', '.join(names)}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(key, f"gains must be finite, got {arr.tolist()}")
    return arr


def _common_denominator(basis: Sequence[DiscreteTF]) -> tuple[np.ndarray, np.ndarray]:
    """The least common denominator of the basis, and each numerator brought onto it.

    The denominator is the product of the basis denominators with every factor they share taken
    once (the least common multiple, by matching their roots): z/(z⁻ⁱ(z − 1)) for i = 0 … 5 share
    the integrator 1 − z⁻¹, so C(z, θ) has one pole at z = 1, not six. Factors that are not shared
    keep their coefficients exactly.
    """
    factors: list[np.ndarray] = []  # coefficient vectors whose product is the LCD (ascending z⁻¹)
    roots: list[np.ndarray] = []  # and their roots
    parts: list[list[int | np.ndarray]] = []  # per basis element: which factors (or root sets) make its denominator
    for b in basis:
        mine: list[int | np.ndarray] = []
        if b.a.size > 1:
            r = np.roots(b.a)
            left = r
            for k, fr in enumerate(roots):
                shared, left = _match(fr, left)
                if shared.size == fr.size and shared.size:
                    mine.append(k)  # this factor divides the element's denominator whole
                elif shared.size:
                    mine.append(shared)  # part of a factor
            if left.size == r.size:  # nothing shared: the element's own coefficients are a new factor
                factors.append(np.asarray(b.a, dtype=float))
                roots.append(r)
                mine.append(len(factors) - 1)
            elif left.size:
                factors.append(np.real(np.poly(left)))
                roots.append(left)
                mine.append(len(factors) - 1)
        parts.append(mine)
    den = np.array([1.0])
    for f in factors:
        den = np.convolve(den, f)
    nums = []
    for b, mine in zip(basis, parts, strict=True):
        whole = {m for m in mine if isinstance(m, int)}
        rest = np.array([1.0])
        for k, f in enumerate(factors):
            if k in whole:
                continue
            # the part of factor k that the element's denominator does not hold
            held = [m for m in mine if not isinstance(m, int)]
            r = roots[k]
            for h in held:
                _, r = _match(h, r)
            rest = np.convolve(rest, f if r.size == roots[k].size else np.real(np.poly(r)))
        nums.append(np.convolve(b.b, rest))
    width = max(max(n.size for n in nums), 1)
    mat = np.array([np.pad(n, (0, width - n.size)) for n in nums])
    return den, mat


def _match(target: np.ndarray, pool: np.ndarray, tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """The roots of ``target`` found in ``pool`` (each used once), and what is left of ``pool``."""
    left = list(pool)
    found = []
    for z in target:
        if not left:
            break
        d = np.abs(np.array(left) - z)
        i = int(np.argmin(d))
        if d[i] <= tol * max(1.0, abs(z)):
            found.append(left.pop(i))
    return np.array(found), np.array(left)


# -- presets ---------------------------------------------------------------------------------
_PID_TERMS = {"P": "KP", "I": "KI", "D": "KD"}


def pid(ts: float, form: str = "backward", terms: str = "PID", tau: float = 0.1,
        discretisation: str = "zoh", bounds: Mapping[str, Any] | None = None) -> LinearController:
    """A PID (or PI, PD: ``terms``) controller in one of the papers' discretisations.

    Parameters
    ----------
    ts : float
        Sampling time.
    form : {"velocity", "filtered", "backward"}
        ``velocity``: mvrft-d eq (1) of section 4, β = [1, 1/(1 − z⁻¹), 1 − z⁻¹];
        ``filtered``: frit-rls section II, φ = disc([1, 1/s, s/(τs + 1)]) with ``discretisation``;
        ``backward``: v-tiger eq (23), β = [1, t_s/(1 − z⁻¹), (1 − z⁻¹)/t_s].
    terms : str
        Which of P, I, D to include, e.g. ``"PI"``.
    tau : float
        Time constant of the approximate derivative (``filtered`` only).
    discretisation : str
        Discretisation of φ_c(s) (``filtered`` only).
    bounds : mapping, optional
        ``{lb, ub}`` box on the gains (lists or name→value maps).
    """
    terms = terms.upper()
    if not terms or any(c not in _PID_TERMS for c in terms) or len(set(terms)) != len(terms):
        raise ConfigError("terms", f"expected a combination of P, I, D, got {terms!r}")
    one = DiscreteTF.gain(1.0, ts)
    if form == "velocity":
        table = {"P": one, "I": DiscreteTF(np.array([1.0]), np.array([1.0, -1.0]), ts),
                 "D": DiscreteTF(np.array([1.0, -1.0]), np.array([1.0]), ts)}
    elif form == "backward":
        table = {"P": one, "I": DiscreteTF(np.array([ts]), np.array([1.0, -1.0]), ts),
                 "D": DiscreteTF(np.array([1 / ts, -1 / ts]), np.array([1.0]), ts)}
    elif form == "filtered":
        checks.positive(tau, "tau", unit="seconds")  # the derivative filter's time constant
        table = {"P": one, "I": discretise(np.array([1.0]), np.array([1.0, 0.0]), ts, discretisation),
                 "D": discretise(np.array([1.0, 0.0]), np.array([tau, 1.0]), ts, discretisation)}
    else:
        raise ConfigError("form", f"unknown PID form {form!r}; choose velocity, filtered or backward")
    order = [c for c in "PID" if c in terms]
    names = tuple(_PID_TERMS[c] for c in order)
    return LinearController(tuple(table[c] for c in order), names,
                            kind=f"pid_{form}" if terms == "PID" else f"{terms.lower()}_{form}",
                            bounds=Bounds.from_config(bounds, names))


def fir(ts: float, order: int = 2, prefix: str = "a", bounds: Mapping[str, Any] | None = None) -> LinearController:
    """FIR controller a₀ + a₁z⁻¹ + … + a_n z⁻ⁿ (``order`` + 1 parameters)."""
    checks.whole(order, "order", 0, checks.LIMITS["fir_order"])
    names = tuple(f"{prefix}{i}" for i in range(order + 1))
    return LinearController(tuple(DiscreteTF.delay(i, ts) for i in range(order + 1)), names, kind="fir",
                            bounds=Bounds.from_config(bounds, names))


def basis(ts: float, basis: Sequence[Mapping[str, Any]], names: Sequence[str] | None = None,
          discretisation: str = "zoh", bounds: Mapping[str, Any] | None = None) -> LinearController:
    """A controller from any list of transfer functions (each ``{num, den}`` or ``{num, den, ts}``)."""
    if not basis:
        raise ConfigError("basis", "give at least one transfer function")
    tfs = tuple(tf_from_config(spec, ts, key=f"basis[{i}]", discretisation=discretisation)
                for i, spec in enumerate(basis))
    names = tuple(names) if names else tuple(f"theta{i}" for i in range(len(tfs)))
    return LinearController(tfs, names, kind="basis", bounds=Bounds.from_config(bounds, names))

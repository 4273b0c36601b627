"""Linear plants: any transfer function, continuous (discretised) or discrete.

The V-Tiger plants G1–G9 (eqs 13–21 of the V-Tiger paper) are configurations of
:class:`LinearPlant` in ``conf/plant/g1.yaml`` … ``g9.yaml``.

>>> p = LinearPlant(num=[0.1], den=[1, -0.9], ts=0.01, sample_time=0.01)
>>> u, y = p.simulate_open_loop(np.ones(3))
>>> np.round(y, 3)
array([0.  , 0.1 , 0.19])
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.transfer import DiscreteTF, realise, sample_state_space, tf_from_config
from plants.base import Plant


class LinearPlant(Plant):
    """A strictly proper linear plant with optional actuator and sensor effects.

    Parameters
    ----------
    num, den : sequence of float
        Transfer function in descending powers of s (``ts`` is None) or of z.
    ts : float or None
        Sampling time of a discrete ``num/den``; None for a continuous one.
    sample_time : float
        Sampling time of the loop (s). A continuous plant is discretised at it.
    discretisation : str
        How a continuous plant is discretised (``zoh`` is exact for a sampled-data loop).
    noise_std : float
        Standard deviation of white Gaussian noise added to the measured output.
    seed : int or None
        Seed of the noise; :meth:`reset` may override it per experiment.
    input_limits : [lo, hi] or None
        Actuator saturation applied to u before the plant.
    input_quantum : float or None
        Actuator resolution: the applied input is rounded to a multiple of it.
    output_quantum : float or None
        Sensor resolution: the measured output is rounded to a multiple of it.
    name : str
        Name used in summaries.
    delay_s : float
        An input (transport) delay in seconds, a whole number of samples: ``z⁻ᵈ`` before the plant.
    """

    def __init__(self, num: Sequence[float], den: Sequence[float], ts: float | None = None,
                 sample_time: float = 0.01, discretisation: str = "zoh", noise_std: float = 0.0,
                 seed: int | None = 0, input_limits: Sequence[float] | None = None,
                 input_quantum: float | None = None, output_quantum: float | None = None,
                 name: str = "tf", delay_s: float = 0.0):
        self.name = str(name)
        self.sample_time = checks.positive(sample_time, "sample_time", unit="seconds")
        self.delay = checks.delay_samples(delay_s, self.sample_time)
        spec = {"num": num, "den": den, "ts": ts}
        if ts is None and not MIN_SAMPLE_TIME <= self.sample_time <= MAX_SAMPLE_TIME:
            raise ConfigError("sample_time", f"{self.sample_time:g} s is outside [{MIN_SAMPLE_TIME:g}, "
                                             f"{MAX_SAMPLE_TIME:g}] s, where a continuous model discretises sensibly")
        try:
            model = tf_from_config(spec, self.sample_time, key="", discretisation=discretisation)
        except ValueError as err:
            if isinstance(err, ConfigError):
                raise
            raise ConfigError("sample_time", f"the model cannot be discretised at {self.sample_time:g} s ({err})") \
                from None
        if ts is None and np.max(np.abs(model.b)) <= 1e-12 * np.max(np.abs(model.a)):
            raise ConfigError("sample_time", f"{self.sample_time:g} s is too short for this plant: its discretised "
                                             "numerator vanishes in rounding")
        self.model: DiscreteTF = model * DiscreteTF.delay(self.delay, self.sample_time) if self.delay else model
        if self.model.relative_degree < 1:
            raise ConfigError("num", "the plant must be strictly proper (y(k) may not depend on u(k)), and this one is "
                                     "biproper: give den a higher degree than num, or a delay (plant.delay_s)")
        self.noise_std = checks.nonnegative(noise_std, "noise_std")
        self.seed = None if seed is None else int(seed)
        self.input_limits = _limits(input_limits)
        self.input_quantum = _quantum(input_quantum, "input_quantum")
        self.output_quantum = _quantum(output_quantum, "output_quantum")
        self.ss = _delayed(_realisation(spec, self.sample_time, discretisation, model), self.delay)
        self.reset()

    # -- Plant interface -------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self._x = np.zeros(self.ss[0].shape[0])
        self._rng = np.random.default_rng(self.seed if seed is None else seed)

    def output(self) -> float:
        y = self.true_output()
        if self.noise_std:
            y += self.noise_std * self._rng.standard_normal()
        return self._quantise_output(y)

    def true_output(self) -> float:
        return float(self.ss[2] @ self._x)

    def apply(self, u: float) -> float:
        ua = float(self.actuate(np.asarray(u)))
        a, b, _ = self.ss
        self._x = a @ self._x + b * ua
        return ua

    def is_open_loop_stable(self) -> bool:
        return bool(np.all(np.abs(self.model.poles) <= 1.0 + 1e-9))

    @property
    def input_range(self) -> tuple[float, float] | None:
        return self.input_limits

    def linear_model(self) -> DiscreteTF:
        return self.model

    # -- static nonlinearities, vectorised -----------------------------------------------------
    @property
    def is_linear(self) -> bool:
        """True when no saturation or quantisation acts: the loop can be solved by filtering."""
        return self.input_limits is None and self.input_quantum is None and self.output_quantum is None

    def actuate(self, u: np.ndarray) -> np.ndarray:
        """The input the actuator applies for command ``u`` (saturation, then quantisation)."""
        if self.input_limits is not None:
            u = np.clip(u, *self.input_limits)
        if self.input_quantum:
            u = self.input_quantum * np.round(u / self.input_quantum)
        return u

    def _quantise_output(self, y):
        if self.output_quantum:
            return self.output_quantum * np.round(np.asarray(y) / self.output_quantum) if np.ndim(y) else \
                float(self.output_quantum * np.round(y / self.output_quantum))
        return y

    def noise(self, n: int, seed: int | None = None) -> np.ndarray:
        """The noise sequence :meth:`output` would add over ``n`` samples after ``reset(seed)``."""
        if not self.noise_std:
            return np.zeros(n)
        rng = np.random.default_rng(self.seed if seed is None else seed)
        return self.noise_std * rng.standard_normal(n)

    def simulate_open_loop(self, u: np.ndarray, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        ua = self.actuate(np.asarray(u, dtype=float))
        y = simulate_ss(self.ss, ua) + self.noise(ua.size, seed)
        self.reset(seed)
        return ua, self._quantise_output(y)


def _realisation(spec: dict, ts: float, discretisation: str, model: DiscreteTF):
    """(A, B, C) of the discrete plant, simulated in state space.

    A continuous plant is realised in state space first and then sampled (matrix exponential), so
    the simulation never goes through the discrete polynomial coefficients, whose rounding moves
    clustered poles (the five-fold poles of G4–G8) and the DC gain by up to a few 1e-4.
    """
    if spec.get("ts") is None and discretisation != "matched":
        sysd = sample_state_space(realise(spec["num"], spec["den"]), ts, discretisation)
    else:  # (a discrete model, or the matched pole-zero mapping, defined on the transfer function only)
        sysd = realise(model.num_z, model.den_z)
    a, b, c, d = (np.asarray(m, dtype=float) for m in sysd)
    if a.shape[0] == 0 or np.any(np.abs(d) > 1e-12 * max(1.0, np.abs(c).max())):
        raise ConfigError("num", "the plant must be strictly proper (y(k) may not depend on u(k))")
    return a, b[:, 0], c[0]


#: The sampling times (s) at which a continuous plant model is discretised.
MIN_SAMPLE_TIME, MAX_SAMPLE_TIME = 1e-7, 1e4


def _delayed(ss, d: int):
    """(A, B, C) of the plant behind an input delay of ``d`` samples (a shift register in front)."""
    if d == 0:
        return ss
    a, b, c = ss
    n = a.shape[0]
    big = np.zeros((n + d, n + d))
    big[:n, :n] = a
    big[:n, n + d - 1] = b  # the plant takes the oldest sample of the register
    big[n + 1:, n:n + d - 1] = np.eye(d - 1) if d > 1 else big[n + 1:, n:n + d - 1]
    bb = np.zeros(n + d)
    bb[n] = 1.0
    return big, bb, np.concatenate([c, np.zeros(d)])


def simulate_ss(ss, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Output of x(k+1) = A x + B u, y = C x from x0 (default: rest), by blocks (:mod:`methods.core.statespace`)."""
    from methods.core.statespace import simulate

    a, b, c = ss
    if u.size == 0:
        return np.zeros(0)
    return simulate(a, b[:, None], c[None, :], np.zeros((1, 1)), u[:, None], x0=x0)[:, 0]


def _quantum(value, key: str) -> float | None:
    if value is None:
        return None
    v = checks.nonnegative(value, key)
    return v or None


def _limits(value) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError("input_limits", f"expected [lo, hi], got {value!r}") from None
    if not lo < hi:
        raise ConfigError("input_limits", f"lower limit {lo} must be below upper limit {hi}")
    return lo, hi

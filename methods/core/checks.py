"""The one family of config-value checks every layer uses.

Each check returns the value in its Python type or raises a :class:`~methods.core.errors.ConfigError`
naming the key, in one wording: ``<key>: must be <what>, got <value>``. A component names its own
key (``sample_time``); the pipeline prefixes the config group (``plant.sample_time``).

>>> whole(3, "repeats", low=1)
3
>>> number("abc", "w", low=0)
Traceback (most recent call last):
...
methods.core.errors.ConfigError: w: must be a non-negative number, got 'abc'
>>> positive(0, "sample_time", unit="seconds")
Traceback (most recent call last):
...
methods.core.errors.ConfigError: sample_time: must be a positive number of seconds, got 0
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

from methods.core.errors import ConfigError

__all__ = ["boolean", "choice", "mapping", "nonnegative", "number", "optional", "positive", "text", "whole"]

T = TypeVar("T")


def _range(low: float | None, high: float | None, open_low: bool) -> str:
    if low is not None and high is not None:
        return f" in {'(' if open_low else '['}{low:g}, {high:g}]"
    if low is not None:
        return f" {'>' if open_low else '>='} {low:g}"
    return f" <= {high:g}" if high is not None else ""


def _what(kind: str, low: float | None, high: float | None, open_low: bool, unit: str) -> str:
    """``a positive number of seconds``, ``a whole number >= 1``, ``a number in (0, 1]``."""
    of = f" of {unit}" if unit else ""
    if low == 0 and high is None and kind == "number":
        return f"a {'positive' if open_low else 'non-negative'} number{of}"
    return f"{'a whole number' if kind == 'whole' else 'a number'}{of}{_range(low, high, open_low)}"


def _is_number(value: Any) -> bool:
    """A finite real number (numpy's included), never a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def number(value: Any, key: str, low: float | None = None, high: float | None = None, *, open_low: bool = False,
           unit: str = "") -> float:
    """A finite number within [low, high] (``open_low``: above ``low``)."""
    ok = _is_number(value) and not (low is not None and (value <= low if open_low else value < low)) \
        and not (high is not None and value > high)
    if not ok:
        raise ConfigError(key, f"must be {_what('number', low, high, open_low, unit)}, got {value!r}")
    return float(value)


def positive(value: Any, key: str, unit: str = "") -> float:
    """A finite number above 0."""
    return number(value, key, 0.0, open_low=True, unit=unit)


def nonnegative(value: Any, key: str, unit: str = "") -> float:
    """A finite number at least 0."""
    return number(value, key, 0.0, unit=unit)


#: Upper bounds of the size keys, checked before anything is allocated: beyond them a run would
#: exhaust memory or run for hours (and no experiment of this field needs more).
LIMITS = {
    "delay_samples": 1_000,       # plant.delay_s / plant.sample_time: the loop's polynomials grow with it
    "repeats": 1_000,             # acquire.repeats, validate.repeats
    "samples": 10_000_000,        # one signal (data.duration, acquire.warmup_s / plant.sample_time) and all
                                  # runs together (acquire.repeats, validate.repeats): 80 MB per signal
    "fir_order": 1_000,           # controller.order
    "particles": 10_000,          # optimiser.n_particles, optimiser.popsize
    "iterations": 1_000_000,      # optimiser.iters, optimiser.max_iter
}


def delay_samples(delay_s: Any, ts: float, key: str = "delay_s") -> int:
    """``delay_s`` as a whole number of samples of ``ts``, within ``LIMITS["delay_samples"]`` (an
    error naming ``key`` otherwise)."""
    v = nonnegative(delay_s, key, unit="seconds")
    d = int(round(v / ts))
    if d > LIMITS["delay_samples"]:
        raise ConfigError(key, f"{delay_s} s is {d:,} samples of {ts} s, above the limit of "
                               f"{LIMITS['delay_samples']:,} (choose a longer sample_time)")
    if abs(d * ts - v) > 1e-9 * max(1.0, v):
        raise ConfigError(key, f"{delay_s} s is not a whole number of samples of {ts} s")
    return d


def samples(n: float, key: str, said: str) -> None:
    """Refuse ``n`` samples beyond ``LIMITS["samples"]``, with ``said`` telling how they add up
    (``"1e+09 s is 100,000,000,000 samples"``)."""
    if n > LIMITS["samples"]:
        raise ConfigError(key, f"{said}, above the limit of {LIMITS['samples']:,} (methods.core.checks.LIMITS)")


def whole(value: Any, key: str, low: int | None = None, high: int | None = None, unit: str = "") -> int:
    """A whole number within [low, high] (an integral float such as 3.0 is accepted)."""
    integral = _is_number(value) and float(value).is_integer()
    if not integral or (low is not None and value < low) or (high is not None and value > high):
        raise ConfigError(key, f"must be {_what('whole', low, high, False, unit)}, got {value!r}")
    return int(value)


def limits(value: Any, key: str) -> tuple[float, float]:
    """An actuator's or sensor's range ``[lo, hi]``: two finite numbers with lo < hi."""
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise ConfigError(key, f"must be [lo, hi], got {value!r}")
    lo, hi = (number(v, key) for v in value)
    if not lo < hi:
        raise ConfigError(key, f"lower limit {lo} must be below upper limit {hi}")
    return lo, hi


def boolean(value: Any, key: str) -> bool:
    """``true`` or ``false`` (never a string or a number read as one)."""
    if not isinstance(value, bool):
        raise ConfigError(key, f"must be true or false, got {value!r}")
    return value


def choice(value: Any, key: str, options: Sequence[str]) -> str:
    """One of ``options``."""
    if not isinstance(value, str) or value not in options:
        raise ConfigError(key, f"must be one of {', '.join(options)}, got {value!r}")
    return value


def text(value: Any, key: str) -> str:
    """A non-empty string."""
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(key, f"must be a non-empty string, got {value!r}")
    return value


def mapping(value: Any, key: str, what: str = "a mapping") -> Mapping[str, Any]:
    """A mapping (``what`` says of what, e.g. ``named gains {KP: .., KI: ..}``)."""
    if not isinstance(value, Mapping):
        raise ConfigError(key, f"must be {what}, got {value!r}")
    return value


def optional(check: Callable[..., T], value: Any, key: str, *args: Any, **kwargs: Any) -> T | None:
    """``check(value, key, ...)``, or None when the value is null."""
    return None if value is None else check(value, key, *args, **kwargs)

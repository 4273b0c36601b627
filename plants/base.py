"""The plant interface: a discrete-time system stepped one sample at a time.

Order inside one sample: measure y(k) with :meth:`Plant.output`, compute u(k) from r(k)
and y(k), apply it with :meth:`Plant.apply`. Plants are strictly proper, so y(k) never depends on
u(k). Actuator limits, quantisation, dead zones, loads and measurement noise belong to the plant.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from methods.core.errors import ConfigError


class Plant(ABC):
    """A simulated plant.

    Attributes
    ----------
    name : str
        Short name used in summaries and tags.
    sample_time : float
        Sampling time in seconds.
    """

    name: str = "plant"
    sample_time: float
    #: Seed of the measurement noise when :meth:`reset` is given none (``plant.seed``).
    seed: int | None = 0

    @abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Return to the initial state; ``seed`` reseeds the measurement noise."""

    @abstractmethod
    def output(self) -> float:
        """Measured output y(k) (with noise and sensor quantisation)."""

    def true_output(self) -> float | None:
        """The output y(k) without measurement noise and sensor quantisation (``None``: not known).

        Validation judges a loop on it: the step figures of a noisy measurement (a peak, the last
        exit from a 2 % band) are extreme-value statistics of the noise, not of the loop. It must
        not draw from the noise generator, so calling it leaves :meth:`output` unchanged.
        """
        return None

    @abstractmethod
    def apply(self, u: float) -> float:
        """Apply u(k), advance to sample k+1, and return the input the actuator really applied."""

    #: The reference model this plant's experiments use (a transfer-function config), taken by the
    #: methods whose reference model is ``auto``; None: scaled to the plant's loop.
    reference_model = None
    #: Units of the measured output and of the input (axis labels; "" for a plant without).
    output_unit: str = ""
    input_unit: str = ""

    @property
    def input_range(self) -> tuple[float, float] | None:
        """The actuator's limits (lo, hi), or None if it has none."""
        return None

    def shaded(self) -> list[tuple[float, float, str]]:
        """Time intervals worth marking on plots (t_on, t_off, label): a load switched on, say."""
        return []

    @property
    def is_linear(self) -> bool:
        """True if the plant is its :meth:`linear_model` exactly (no saturation, quantisation, dead zone)."""
        return False

    @property
    def has_dead_zone(self) -> bool:
        """True if the plant has an input dead zone (a band of inputs that do not move it)."""
        return False

    @property
    def prediction_caveat(self) -> str:
        """What a data-based prediction (which assumes a linear plant) cannot know about this plant."""
        if self.is_linear:
            return ""
        return ("the prediction assumes a linear plant: this one is not (saturation, quantisation or friction); "
                "their effect enters only as far as this data shows it, and the band does not cover it")

    #: The compiled kernel that steps this plant inside the online loop (:mod:`pipeline.stages.compiled`), if any.
    kernel: str | None = None

    def kernel_spec(self, n: int) -> dict[str, Any] | None:
        """The parameters of :attr:`kernel` after :meth:`reset`, for a run of ``n`` samples (None:
        no kernel; the loop steps :meth:`output` and :meth:`apply` in Python)."""
        return None

    def is_open_loop_stable(self) -> bool:
        """Whether an open-loop experiment stays bounded (override where known)."""
        return True

    def require_open_loop_stable(self, key: str) -> None:
        """Refuse an open-loop experiment (named by the config ``key`` that asked for it) on a plant
        that does not stay bounded without a controller."""
        if not self.is_open_loop_stable():
            raise ConfigError(key, f"plant {self.name} is unstable in open loop; use acquire.loop=closed with a "
                                   "stabilising initial controller")

    def linear_model(self):
        """The plant's linear discrete model (:class:`~methods.core.transfer.DiscreteTF`), or ``None``.

        Validation uses it for margins and closed-loop stability where the loop is linear.
        """
        return None

    # -- runs on real hardware (overridden by a live device) ---------------------------------
    #: False for a live device: every loop on it is a real experiment, so validation runs only its
    #: own (no extra runs to check the prediction against).
    simulated: bool = True

    def hold_safe(self, why: str = "") -> None:
        """Apply the safe input now: on any error or interrupt inside a loop (a simulator: nothing)."""
        return None

    def finish(self) -> None:
        """The end of a run (a device: the safe input, and its deadline misses judged; may raise)."""
        return None

    def run_metrics(self) -> dict[str, float]:
        """Figures of the plant's own session (a device: samples and deadline misses) for the summary."""
        return {}

    def record_to(self, path) -> None:
        """Log every exchange to ``path`` as it happens (a device; a simulator keeps no session log)."""
        return None

    def close(self) -> None:
        """Release what the plant holds (a device: the safe input, then disconnect)."""
        return None

    @property
    def where(self) -> str:
        """The plant as a plan names it (a device: with its address)."""
        return self.name

    def limits_text(self) -> list[str]:
        """The limits that hold on this plant's input and output, in words (a dry run prints them)."""
        lim = self.input_range
        return [f"input limits {list(lim)}" if lim is not None else "no input limits"]

    # -- vectorised paths (overridden by linear plants) ----------------------------------------
    def simulate_open_loop(self, u: np.ndarray, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Apply the input sequence ``u``; return (applied input, measured output)."""
        self.reset(seed)
        y = np.full(u.size, np.nan)
        ua = np.full(u.size, np.nan)
        done = 0
        with guarded_run(self, lambda: {"r": u[:done], "u": ua[:done], "y": y[:done]}):
            for k in range(u.size):
                y[k] = self.output()
                ua[k] = self.apply(float(u[k]))
                done = k + 1
        return ua, y


@contextlib.contextmanager
def guarded_run(plant: Plant, recorded: Callable[[], dict[str, np.ndarray]]) -> Iterator[None]:
    """One run of a loop on ``plant``: :meth:`Plant.finish` at its end; on any error or interrupt
    (the device's own faults, Ctrl-C) the safe input, and the samples ``recorded()`` gives at that
    moment attached to the exception (``err.partial``: name → array), so that the run's files keep
    every one of them."""
    try:
        yield
        plant.finish()
    except BaseException as err:
        plant.hold_safe("stopped")
        if getattr(err, "partial", None) is None:
            with contextlib.suppress(AttributeError):  # (an exception type without a __dict__)
                err.partial = {k: np.asarray(v, dtype=float).copy()  # type: ignore[attr-defined]
                               for k, v in recorded().items()}
        raise

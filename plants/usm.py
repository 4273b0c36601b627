"""Ultrasonic motor (USM) position loop: the Canon UA60 set-up of the M-VRFT-D paper.

Signal path, sampled at ``sample_time`` (section 5 of the paper):
    u (phase difference, deg) ─► limit ±input_limit, steps of input_quantum ─► delay ─► dead zone D_a(u)
      ─► speed lag  T v' = K_v·D(u) − v ─► angle θ = ∫ v ─► shaft coupling ─► encoder (counts) ─► y (deg)

The values of the parameters are stated once, in ``conf/plant/usm.yaml`` (the constructor's defaults
equal them, which a test checks); here are their reasons. The ideal structure (dead zone + linear
G) is what M-VRFT-D assumes; with it alone (``ideal=True``) the method fits the plant exactly and J
falls to ≈ 0.1, far below the hardware's 82 (Table 1, Case 1). A real USM is not that plant: the
defaults add what the hardware has and the method cannot represent.

* ``input_limit``, ``input_quantum``: the driver's phase-difference range and its steps
  ("steps of 1.406°", i.e. 180/128).
* ``dead_zone_pos`` / ``dead_zone_neg``: the measured dead-zone curve of the paper's Figure 4 is
  not symmetric about zero, while the compensator D̂_a is; their mean is what reproduces the
  paper's initial experiment (J0¹ of Case 1).
* ``load_dead_zone``: the 0.1 N·m brake widens the dead zone to ≈ 30° (Figure 4), and
  ``load_speed_gain`` lowers the slope of the speed curve beyond it.
* ``speed_gain``, ``time_constant``: the slope of the speed curve beyond the dead zone and the
  first-order lag of the rotor's speed.
* ``friction_ripple`` with ``ripple_period_deg``: the stator–rotor friction, hence the dead zone,
  varies with the shaft angle, so no single â is right everywhere (``speed_ripple`` does the same
  for the slope; off by default).
* ``stiction`` with ``stick_speed``: breaking away from rest needs a wider dead zone than keeping
  moving.
* ``speed_limit``: the speed curve bends over (v = v_max·tanh(K_v·D/v_max)) instead of growing
  linearly with the phase difference.
* ``input_delay``: the driver applies a command a sample after it is computed.
* ``resonance_hz``, ``resonance_damping``: the shaft coupling between motor and encoder. It is what
  separates the methods as on the hardware: M-VRFT reaches its KD bound and excites it.
* ``encoder_resolution`` and ``noise_std``: quantisation and jitter of the measured angle;
  M⁻¹ amplifies both by ≈ 130 (Case 1) to ≈ 10³ (Case 3) at high frequency.

``reference_model`` is the reference model of the paper's experiments (section 5.1), which the
methods with ``reference_model: auto`` take on this plant (it has no linear model to scale one to).

The load is on for ``plant=usm_load`` (``load: true``) and off for ``plant=usm``; a
``load_schedule`` (list of [t_on, t_off] in seconds) switches it during a run, for online tuning.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.transfer import FilterState, discretise
from plants.base import Plant

#: The reference model of the paper's experiments (section 5.1): (0.001 s + 1)² / (0.005 s + 1)².
PAPER_REFERENCE_MODEL = {"num": [1.0e-6, 2.0e-3, 1.0], "den": [2.5e-5, 1.0e-2, 1.0], "ts": None}


def check_schedule(schedule: Sequence[Sequence[float]] | None,
                   key: str = "load_schedule") -> tuple[tuple[float, float], ...]:
    """Validate a list of [t_on, t_off] intervals: non-negative, increasing, not overlapping."""
    if not schedule:
        return ()
    out = []
    for i, item in enumerate(schedule):
        try:
            on, off = (float(v) for v in item)
        except (TypeError, ValueError):
            raise ConfigError(f"{key}[{i}]", f"expected [t_on, t_off] in seconds, got {item!r}") from None
        if on < 0 or off < 0:
            raise ConfigError(f"{key}[{i}]", f"times must be non-negative, got [{on}, {off}]")
        if not off > on:
            raise ConfigError(f"{key}[{i}]", f"t_off must be after t_on, got [{on}, {off}]")
        out.append((on, off))
    out.sort()
    for (a0, a1), (b0, b1) in itertools.pairwise(out):
        if b0 < a1:
            raise ConfigError(key, f"intervals [{a0}, {a1}] and [{b0}, {b1}] overlap")
    return tuple(out)


class UltrasonicMotor(Plant):
    """Simulated USM with phase-difference input and encoder output (parameters in the module doc)."""

    def __init__(self, name: str = "usm", sample_time: float = 1e-3, load: bool = False,
                 load_schedule: Sequence[Sequence[float]] | None = None,
                 input_limit: float = 90.0, input_quantum: float = 180.0 / 128,
                 dead_zone_pos: float = 19.0, dead_zone_neg: float = 21.0, load_dead_zone: float = 10.0,
                 speed_gain: float = 3.5, load_speed_gain: float = 0.85, time_constant: float = 0.004,
                 speed_limit: float | None = 200.0, friction_ripple: float = 0.05, ripple_period_deg: float = 40.0,
                 encoder_resolution: float | None = 0.036, noise_std: float = 0.0,
                 stiction: float = 0.2, stick_speed: float = 5.0, input_delay: int = 1, speed_ripple: float = 0.0,
                 resonance_hz: float | None = 100.0, resonance_damping: float = 0.1,
                 seed: int | None = 0, ideal: bool = False,
                 reference_model: Mapping[str, Any] | None = PAPER_REFERENCE_MODEL):
        self.name = str(name)
        self.sample_time = checks.positive(sample_time, "sample_time", unit="seconds")
        self.load = checks.boolean(load, "load")
        self.load_schedule = check_schedule(load_schedule)
        self.input_limit = checks.positive(input_limit, "input_limit")
        self.input_quantum = None if not input_quantum else checks.positive(input_quantum, "input_quantum")
        self.dead_zone_pos = checks.nonnegative(dead_zone_pos, "dead_zone_pos")
        self.dead_zone_neg = checks.nonnegative(dead_zone_neg, "dead_zone_neg")
        self.load_dead_zone = checks.nonnegative(load_dead_zone, "load_dead_zone")
        self.speed_gain = checks.positive(speed_gain, "speed_gain")
        self.load_speed_gain = checks.positive(load_speed_gain, "load_speed_gain")
        self.time_constant = checks.positive(time_constant, "time_constant", unit="seconds")
        self.speed_limit = None if speed_limit is None else checks.positive(speed_limit, "speed_limit")
        self.friction_ripple = checks.nonnegative(friction_ripple, "friction_ripple")
        if self.friction_ripple >= 1:
            raise ConfigError("friction_ripple",
                              f"must be below 1 (a fraction of the dead zone), got {friction_ripple}")
        self.ripple_period_deg = checks.positive(ripple_period_deg, "ripple_period_deg")
        self.encoder_resolution = (None if not encoder_resolution
                                   else checks.positive(encoder_resolution, "encoder_resolution"))
        self.noise_std = checks.nonnegative(noise_std, "noise_std")
        self.speed_ripple = checks.nonnegative(speed_ripple, "speed_ripple")
        if self.speed_ripple >= 1:
            raise ConfigError("speed_ripple", f"must be below 1 (a fraction of the speed), got {speed_ripple}")
        self.resonance_hz = None if not resonance_hz else checks.positive(resonance_hz, "resonance_hz")
        self.resonance_damping = checks.positive(resonance_damping, "resonance_damping")
        self.stiction = checks.nonnegative(stiction, "stiction")
        self.stick_speed = checks.nonnegative(stick_speed, "stick_speed")
        self.input_delay = checks.whole(input_delay, "input_delay", 0, unit="samples")
        self.seed = None if seed is None else int(seed)
        self.ideal = bool(ideal)
        self.reference_model = None if reference_model is None else dict(reference_model)
        if self.ideal:
            mean = 0.5 * (self.dead_zone_pos + self.dead_zone_neg)
            self.dead_zone_pos = self.dead_zone_neg = mean
            self.friction_ripple = 0.0
            self.speed_limit = None
            self.encoder_resolution = None
            self.noise_std = 0.0
            self.stiction = 0.0
            self.speed_ripple = 0.0
            self.input_delay = 0
            self.resonance_hz = None
        self._alpha = math.exp(-self.sample_time / self.time_constant)
        self._coupling = None
        if self.resonance_hz:
            wn = 2 * math.pi * self.resonance_hz
            zeta = self.resonance_damping
            self._coupling = FilterState(discretise(np.array([wn * wn]), np.array([1.0, 2 * zeta * wn, wn * wn]),
                                                    self.sample_time, "zoh"))
        self.reset()

    # -- what the methods may be told about (for tests and docs) ---------------------------------
    @property
    def has_dead_zone(self) -> bool:
        return max(self.dead_zone_pos, self.dead_zone_neg, self.load_dead_zone) > 0

    def effective_dead_zone(self, loaded: bool | None = None) -> float:
        """Mean of the two dead-zone widths with or without the load (the â a method should find)."""
        loaded = self.load if loaded is None else loaded
        return 0.5 * (self.dead_zone_pos + self.dead_zone_neg) + (self.load_dead_zone if loaded else 0.0)

    output_unit = "deg"
    input_unit = "deg"

    def linear_model(self):
        """The USM is not linear (dead zone): no margins are computed."""
        return None

    @property
    def prediction_caveat(self) -> str:
        dz = self.effective_dead_zone(self.load)
        load = " and a load that switches" if self.load_schedule else ""
        return (f"the prediction assumes a linear plant; the USM has a dead zone (about {dz:g} deg of phase "
                f"difference){load}: the prediction sees only the linear behaviour it averages to over this data "
                "(a smaller gain, a slower loop), not the stick near zero speed, and its band (the data's noise) "
                "does not cover it")

    @property
    def input_range(self) -> tuple[float, float]:
        return -self.input_limit, self.input_limit

    def shaded(self) -> list[tuple[float, float, str]]:
        return [(on, off, "load") for on, off in self.load_schedule]

    # -- Plant interface -------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self._k = 0
        self._theta = 0.0
        self._v = 0.0
        self._pending = [0.0] * self.input_delay
        if self._coupling is not None:
            self._coupling.reset()
        self._rng = np.random.default_rng(self.seed if seed is None else seed)

    kernel = "usm"

    def kernel_spec(self, n: int) -> dict[str, Any]:
        """The parameters of :meth:`output` and :meth:`apply` for the compiled online loop
        (:mod:`pipeline.stages.compiled`), in its order, after :meth:`reset`: the noise of ``n``
        samples drawn now from the plant's stream, as ``output`` would draw it sample by sample."""
        f = lambda v: float(v or 0.0)
        coupling = self._coupling
        return {"ts": f(self.sample_time), "input_limit": f(self.input_limit), "input_quantum": f(self.input_quantum),
                "dz_pos": f(self.dead_zone_pos), "dz_neg": f(self.dead_zone_neg), "load_dz": f(self.load_dead_zone),
                "speed_gain": f(self.speed_gain), "load_speed_gain": f(self.load_speed_gain),
                "tau": f(self.time_constant), "alpha_p": f(self._alpha), "speed_limit": f(self.speed_limit),
                "friction_ripple": f(self.friction_ripple), "ripple_period": f(self.ripple_period_deg),
                "encoder": f(self.encoder_resolution), "noise_std": f(self.noise_std),
                "noise": self._rng.standard_normal(n) if self.noise_std else np.zeros(max(n, 1)),
                "speed_ripple": f(self.speed_ripple), "stiction": f(self.stiction), "stick_speed": f(self.stick_speed),
                "delay": int(self.input_delay), "load": bool(self.load),
                "schedule": np.array(self.load_schedule, dtype=float).reshape(-1, 2),
                "cb": np.array([] if coupling is None else coupling.b, dtype=float),
                "ca": np.array([] if coupling is None else coupling.a, dtype=float)}

    def loaded(self, t: float) -> bool:
        if self.load_schedule:
            for on, off in self.load_schedule:  # noqa: SIM110 - a plain loop: this runs every sample
                if on <= t < off:
                    return True
            return False
        return self.load

    def output(self) -> float:
        # (true_output() inlined: this runs every sample)
        y = self._theta if self._coupling is None else self._coupling.output
        if self.noise_std:
            y += self.noise_std * self._rng.standard_normal()
        if self.encoder_resolution:
            y = self.encoder_resolution * round(y / self.encoder_resolution)
        return y

    def true_output(self) -> float:
        # the encoder sits behind the shaft coupling's resonance, if any (strictly proper: state only)
        return self._theta if self._coupling is None else self._coupling.output

    def apply(self, u: float) -> float:
        # (the driver's limit and steps, and loaded(), inline, the settings read once: this runs every sample)
        lim, quantum = self.input_limit, self.input_quantum
        ua = min(max(float(u), -lim), lim)
        if quantum:
            ua = quantum * round(ua / quantum)
        if self.input_delay:
            pending = self._pending
            pending.append(ua)
            u_now = pending.pop(0)
        else:
            u_now = ua
        t = self._k * self.sample_time
        loaded = self.load
        if self.load_schedule:
            loaded = False
            for on, off in self.load_schedule:
                if on <= t < off:
                    loaded = True
                    break
        theta, v = self._theta, self._v
        phase = math.sin(2 * math.pi * theta / self.ripple_period_deg)
        ripple = 1.0 + self.friction_ripple * phase
        extra = self.load_dead_zone if loaded else 0.0
        if self.stiction and abs(v) < self.stick_speed:
            ripple *= 1.0 + self.stiction  # breaking away from rest needs more than keeping moving
        if u_now > 0:
            drive = max(u_now - (self.dead_zone_pos + extra) * ripple, 0.0)
        else:
            drive = min(u_now + (self.dead_zone_neg + extra) * ripple, 0.0)
        v_ss = self.speed_gain * (self.load_speed_gain if loaded else 1.0) * drive
        if self.speed_ripple:
            v_ss *= 1.0 + self.speed_ripple * math.cos(2 * math.pi * theta / self.ripple_period_deg)
        if self.speed_limit:
            v_ss = self.speed_limit * math.tanh(v_ss / self.speed_limit)
        # exact ZOH solution of T v' = v_ss − v over one sample, and of θ' = v
        dv = v - v_ss
        alpha = self._alpha
        self._theta = theta = theta + (v_ss * self.sample_time + dv * self.time_constant * (1.0 - alpha))
        self._v = v_ss + dv * alpha
        if self._coupling is not None:
            self._coupling.step(theta)
        self._k += 1
        return ua

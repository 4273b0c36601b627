"""Geared DC motor speed loop: the experiment of section 4 of the V-Tiger paper.

The paper's set-up: a geared DC motor (Bringsmart JGA25-371, 1:21.3), an encoder of 12 counts per
motor revolution read through an F/V converter (NJM4151) and a 12-bit ADC, input limited to
0–5 V and quantised to 8 bits (PWM), t_s = 0.01 s. The paper gives no motor constants; the values
below are those of a small 12 V gear motor of this type run at 5 V, chosen so that the paper's
operating point (20 → 30 rpm at the output shaft) needs about 1–1.5 V, and so that the
Ziegler–Nichols PID's response to the filtered step overshoots, as the paper's y₀₀ of Fig. 6 does
(V-Tiger's response "had smaller overshoot and settling time" than it):

* ``gain_rpm_per_v`` 25 rpm/V at the output shaft beyond the friction voltage (the 12 V,
  ≈ 280 rpm version of this motor), with the electrical time constant ``tau_elec`` 3 ms
  (armature L/R) and the mechanical ``tau_mech`` 0.2 s (rotor plus the gearhead's and the
  coupled encoder disc's reflected inertia);
* ``friction_v`` 0.4 V: the Coulomb friction the driver must overcome before the shaft turns (a
  dead band at the input, far below the operating point);
* the F/V converter's smoothing, first order with ``tau_fv`` 0.1 s. The encoder's pulse rate at
  25 rpm is only 25/60 · 21.3 · 12 ≈ 106 Hz, so the converter needs a long time constant: 0.1 s
  leaves a ripple of 1/(2π · 106 Hz · 0.1 s) ≈ 1.5 % of the speed, ≈ 0.3 rpm, which is
  ``noise_std_rpm`` (white, after the converter, with its electrical noise; ``noise_std``, the name
  every simulated plant has, is its alias): one run is noisy
  and the paper averaged 50 of them;
* the ADC: 12 bits over ``adc_range_rpm`` 0–100 rpm (0.024 rpm per count);
* ``input_delay`` one sample: the microcomputer writes the PWM duty computed from y(k) at the
  next tick (computation and PWM update take a sample).

The measured output is the speed in rpm after the converter, noise and ADC; :meth:`DCMotor.true_output`
is the converter's output without noise and ADC. The input the driver applies is clipped to
[0, 5] V and rounded to 5/255 V. With these values the linear model has the ultimate gain
K_u = 0.70 V/rpm at T_u = 0.221 s, and the ZN PID's response to the filtered 20 → 30 rpm step
overshoots by about 7 % and settles (2 %) in about 0.5 s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError
from methods.core.transfer import DiscreteTF, discretise, realise, sample_state_space
from plants.base import Plant


class DCMotor(Plant):
    """Simulated geared DC motor speed loop (parameters in the module doc)."""

    def __init__(self, name: str = "dc_motor", sample_time: float = 0.01, gain_rpm_per_v: float = 25.0,
                 tau_mech: float = 0.2, tau_elec: float = 0.003, friction_v: float = 0.4, tau_fv: float = 0.1,
                 input_limits: tuple[float, float] = (0.0, 5.0), input_bits: int = 8, adc_bits: int = 12,
                 adc_range_rpm: float = 100.0, noise_std_rpm: float = 0.3, input_delay: int = 1,
                 seed: int | None = 0, noise_std: float | None = None):
        self.name = str(name)
        self.sample_time = checks.positive(sample_time, "sample_time", unit="seconds")
        for key, v in (("gain_rpm_per_v", gain_rpm_per_v), ("tau_mech", tau_mech), ("tau_elec", tau_elec),
                       ("tau_fv", tau_fv), ("adc_range_rpm", adc_range_rpm)):
            checks.positive(v, key)
        checks.nonnegative(friction_v, "friction_v")
        if noise_std is not None:  # the name every simulated plant has, in the plant's unit (rpm)
            noise_std_rpm = noise_std
        checks.nonnegative(noise_std_rpm, "noise_std" if noise_std is not None else "noise_std_rpm", unit="rpm")
        self.input_delay = checks.whole(input_delay, "input_delay", 0, unit="samples")
        lo, hi = (float(v) for v in input_limits)
        if not lo < hi:
            raise ConfigError("input_limits", f"lower limit {lo} must be below upper limit {hi}")
        self.input_limits = (lo, hi)
        input_bits = checks.whole(input_bits, "input_bits", 0, 32, unit="bits")  # (0: no quantisation)
        adc_bits = checks.whole(adc_bits, "adc_bits", 0, 32, unit="bits")
        self.input_quantum = (hi - lo) / (2 ** input_bits - 1) if input_bits else None
        self.adc_quantum = adc_range_rpm / (2 ** adc_bits - 1) if adc_bits else None
        self.adc_range = float(adc_range_rpm)
        self.friction_v = float(friction_v)
        self.noise_std = float(noise_std_rpm)
        self.seed = None if seed is None else int(seed)
        self.gain, self.tau_mech, self.tau_elec, self.tau_fv = float(gain_rpm_per_v), tau_mech, tau_elec, tau_fv
        # motor (electrical and mechanical lags) followed by the F/V ripple filter, sampled exactly
        den = np.polymul(np.polymul([tau_elec, 1.0], [tau_mech, 1.0]), [tau_fv, 1.0])
        a, b, c, _ = sample_state_space(realise(np.array([self.gain]), den), self.sample_time, "zoh")
        self._a, self._b, self._c = (np.ascontiguousarray(m, dtype=float) for m in (a, b[:, 0], c[0]))
        model = discretise(np.array([self.gain]), den, self.sample_time, "zoh")
        if input_delay:
            model = DiscreteTF(b=np.concatenate([np.zeros(input_delay), model.b]), a=model.a, ts=model.ts)
        self._model = model
        self.reset()

    output_unit = "rpm"
    input_unit = "V"

    @property
    def has_dead_zone(self) -> bool:
        return self.friction_v > 0  # (the friction band)

    @property
    def input_range(self) -> tuple[float, float]:
        return self.input_limits

    def linear_model(self) -> DiscreteTF:
        """Voltage above the friction → measured speed (rpm), without quantisation and noise."""
        return self._model

    def reset(self, seed: int | None = None) -> None:
        self._x = np.zeros(self._a.shape[0])
        self._pending = [0.0] * self.input_delay
        self._rng = np.random.default_rng(self.seed if seed is None else seed)

    kernel = "dc_motor"

    def kernel_spec(self, n: int) -> dict[str, Any]:
        """The parameters of :meth:`output` and :meth:`apply` for the compiled loop
        (:mod:`pipeline.stages.compiled`), in its order, after :meth:`reset`: the noise of ``n``
        samples drawn now from the plant's stream, as ``output`` would draw it sample by sample."""
        lo, hi = self.input_limits
        return {"a": self._a, "b": self._b, "c": self._c, "lo": float(lo), "hi": float(hi),
                "input_quantum": float(self.input_quantum or 0.0), "adc_quantum": float(self.adc_quantum or 0.0),
                "adc_range": float(self.adc_range), "friction": float(self.friction_v),
                "noise_std": float(self.noise_std),
                "noise": self._rng.standard_normal(n) if self.noise_std else np.zeros(max(n, 1)),
                "delay": int(self.input_delay)}

    def true_output(self) -> float:
        """The F/V converter's output (rpm), before its noise and the ADC."""
        return float(self._c @ self._x)

    def output(self) -> float:
        y = self.true_output()
        if self.noise_std:
            y += self.noise_std * self._rng.standard_normal()
        y = min(max(y, 0.0), self.adc_range)
        if self.adc_quantum:
            y = self.adc_quantum * round(y / self.adc_quantum)
        return y

    def apply(self, u: float) -> float:
        lo, hi = self.input_limits
        ua = min(max(float(u), lo), hi)
        if self.input_quantum:
            ua = lo + self.input_quantum * round((ua - lo) / self.input_quantum)
        applied = ua
        if self.input_delay:
            self._pending.append(ua)
            ua = self._pending.pop(0)
        drive = max(ua - self.friction_v, 0.0)
        self._x = self._a @ self._x + self._b * drive
        return applied

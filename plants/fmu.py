"""A co-simulation FMU as a plant, stepped one sample at a time through FMPy.

The FMU (FMI 2.0 or 3.0 co-simulation; a model-exchange-only FMU is refused by name) holds the
plant's physics. Around it this class puts what the loop's hardware adds, as every simulated plant
of the project has it: the actuator (``input_limits``, ``input_bits`` over that range,
``input_delay`` samples of computation delay) and the sensor (white ``noise_std`` from the plant's
own stream, ``output_range``, ``output_bits``). :meth:`FMUPlant.true_output` is the FMU's output
before the sensor. One sample: :meth:`output` reads the output variable, :meth:`apply` writes the
input variable and calls ``doStep`` over one ``sample_time``.

The FMU's variable names, causalities and units are checked against the config with one-line
errors that name the key (``plant.output: 'sped' is not a variable of dc_motor.fmu; did you mean
speed?``).
"""

from __future__ import annotations

import ctypes
import difflib
import math
import shutil
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from methods.core import checks
from methods.core.errors import ConfigError, PlantError
from plants.base import Plant

__all__ = ["FMUPlant"]


class FMUPlant(Plant):
    """A plant whose dynamics are a co-simulation FMU.

    Parameters
    ----------
    path : str
        The ``.fmu`` file (relative paths from the launch folder), or ``example:<name>``
        (``example:<name>:fmi3``) for one of the project's own FMUs (:mod:`plants.fmus`, built once
        into the user's cache).
    input, output : str
        The FMU's input variable (u) and output variable (y): real, causality input and output.
    sample_time : float
        The communication step, s: one ``doStep`` per sample.
    parameters : mapping or None
        Values of the FMU's parameters (causality parameter), set before initialisation.
    start_values : mapping or None
        Start values of other variables (an input's initial value, a state's), set before initialisation.
    input_unit, output_unit : str or None
        The units the config expects; checked against those the FMU declares (None: the FMU's).
    input_limits : [lo, hi] or None
        The actuator's range: u is clipped to it before the FMU.
    input_bits : int
        The actuator's resolution over ``input_limits`` (0: none).
    input_delay : int
        Samples between computing u(k) and applying it (0: applied at once).
    noise_std : float
        White measurement noise, in the output's unit.
    output_range : [lo, hi] or None
        The sensor's range: y is clipped to it.
    output_bits : int
        The sensor's resolution over ``output_range`` (0: none).
    seed : int or None
        Seed of the measurement noise.
    name : str or None
        Name in summaries (default: the FMU's model name).
    reference_model : mapping or None
        The reference model M ({num, den}) the methods with ``reference_model: auto`` take on this
        plant (an FMU has no linear model to scale one to); None: such a method asks for one.
    """

    def __init__(self, path: str, input: str, output: str, sample_time: float,
                 parameters: Mapping[str, float] | None = None, start_values: Mapping[str, float] | None = None,
                 input_unit: str | None = None, output_unit: str | None = None,
                 input_limits: Sequence[float] | None = None, input_bits: int = 0, input_delay: int = 0,
                 noise_std: float = 0.0, output_range: Sequence[float] | None = None, output_bits: int = 0,
                 seed: int | None = 0, name: str | None = None, reference_model: Mapping[str, Any] | None = None):
        from fmpy import read_model_description

        self.path = _fmu_file(path)
        try:
            md = read_model_description(str(self.path))
        except Exception as err:  # noqa: BLE001 - FMPy's parse errors are of many types: one line names the file
            raise ConfigError("path", f"{self.path} is not an FMU FMPy can read ({' '.join(str(err).split())[:160]})") \
                from None
        if md.fmiVersion not in ("2.0", "3.0"):
            raise ConfigError("path", f"{self.path.name} is an FMI {md.fmiVersion} FMU; plant=fmu steps FMI 2.0 and "
                                      "3.0 co-simulation FMUs")
        self._fmi3 = md.fmiVersion == "3.0"
        if md.coSimulation is None:
            raise ConfigError("path", f"{self.path.name} has no co-simulation interface (model exchange only)")
        self.sample_time = checks.positive(sample_time, "sample_time", unit="seconds")
        self.name = str(name) if name else md.modelName
        self._guid, self._model_id = md.guid, md.coSimulation.modelIdentifier
        variables = {v.name: v for v in md.modelVariables}
        self._vr_u = self._variable(variables, input, "input", ("input",))
        self._vr_y = self._variable(variables, output, "output", ("output",))
        self.input_unit = _unit(variables[input], input_unit, "input_unit")
        self.output_unit = _unit(variables[output], output_unit, "output_unit")
        self._starts = self._settings(variables, parameters, "parameters", ("parameter",)) + \
            self._settings(variables, start_values, "start_values", ("input", "local", "output", "independent"))
        self.input_limits = checks.optional(checks.limits, input_limits, "input_limits")
        self.output_range = checks.optional(checks.limits, output_range, "output_range")
        self.input_quantum = _quantum(input_bits, self.input_limits, "input_bits", "input_limits")
        self.output_quantum = _quantum(output_bits, self.output_range, "output_bits", "output_range")
        self.input_delay = checks.whole(input_delay, "input_delay", 0, 1000, unit="samples")
        self.noise_std = checks.nonnegative(noise_std, "noise_std")
        self.seed = checks.optional(checks.whole, seed, "seed", 0)
        self.reference_model = None if reference_model is None else dict(checks.mapping(reference_model,
                                                                                          "reference_model"))
        self._fmu = None  # (instantiated at the first reset: composing a config loads no binary)
        self._t = 0.0
        self._pending: list[float] = []
        self._rng = np.random.default_rng(self.seed)

    def _variable(self, variables: dict[str, Any], name: Any, key: str, causalities: tuple[str, ...]) -> int:
        name = checks.text(name, key)
        if name not in variables:
            close = difflib.get_close_matches(name, list(variables), n=1)
            hint = f"; did you mean {close[0]}?" if close else f" (its variables: {', '.join(list(variables)[:12])})"
            raise ConfigError(key, f"{name!r} is not a variable of {self.path.name}{hint}")
        v = variables[name]
        real = "Float64" if self._fmi3 else "Real"
        if v.type != real or v.causality not in causalities:
            raise ConfigError(key, f"{name!r} of {self.path.name} is a {v.type} of causality {v.causality}; "
                                   f"{key} must be a {real} of causality {' or '.join(causalities)}")
        return int(v.valueReference)

    def _settings(self, variables: dict[str, Any], values: Mapping[str, Any] | None, key: str,
                  causalities: tuple[str, ...]) -> list[tuple[int, float]]:
        out = []
        for name, value in (checks.mapping(values, key) if values is not None else {}).items():
            vr = self._variable(variables, name, f"{key}.{name}", causalities)
            if variables[name].variability == "constant":
                raise ConfigError(f"{key}.{name}", f"{name!r} is a constant of {self.path.name}: it cannot be set")
            out.append((vr, checks.number(value, f"{key}.{name}")))
        return out

    # -- the FMU's life -------------------------------------------------------------------
    def _instantiate(self) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        folder = extract(str(self.path))
        fmu = (FMU3Slave if self._fmi3 else FMU2Slave)(guid=self._guid, unzipDirectory=folder, instanceName=self.name,
                                                       modelIdentifier=self._model_id)
        try:
            fmu.instantiate()
        except Exception as err:  # noqa: BLE001 - a binary that does not load: one line naming the file
            shutil.rmtree(folder, ignore_errors=True)
            raise ConfigError("path", f"{self.path.name} cannot be instantiated on this platform "
                                      f"({' '.join(str(err).split())[:160]})") from None
        self._fmu = fmu
        self._set = fmu.setFloat64 if self._fmi3 else fmu.setReal  # (the start values)
        # one sample's calls through FMI's own functions on buffers made once (FMPy's getReal and
        # setReal build two ctypes arrays per call: a fifth of a sample's time)
        vr_y, vr_u = (ctypes.c_uint * 1)(self._vr_y), (ctypes.c_uint * 1)(self._vr_u)
        self._y_buf, self._u_buf = (ctypes.c_double * 1)(), (ctypes.c_double * 1)()
        get, put = (fmu.fmi3GetFloat64, fmu.fmi3SetFloat64) if self._fmi3 else (fmu.fmi2GetReal, fmu.fmi2SetReal)
        extra = (1,) if self._fmi3 else ()  # (FMI 3.0 also counts the values)
        self._read = lambda: get(fmu.component, vr_y, 1, self._y_buf, *extra)
        self._write = lambda: put(fmu.component, vr_u, 1, self._u_buf, *extra)
        self._finalizer = weakref.finalize(self, _release, fmu, folder)

    def reset(self, seed: int | None = None) -> None:
        if self._fmu is None:
            self._instantiate()
        else:
            self._call("Reset", self._fmu.reset)
        fmu = self._fmu
        if not self._fmi3:
            self._call("fmi2SetupExperiment", fmu.setupExperiment, startTime=0.0)
        if self._starts:
            vrs, values = zip(*self._starts, strict=True)
            self._call("setting start values", self._set, list(vrs), list(values))
        if self._fmi3:
            self._call("fmi3EnterInitializationMode", fmu.enterInitializationMode, startTime=0.0)
        else:
            self._call("fmi2EnterInitializationMode", fmu.enterInitializationMode)
        self._call("ExitInitializationMode", fmu.exitInitializationMode)
        self._t = 0.0
        self._pending = [self._clip(0.0)] * self.input_delay
        self._rng = np.random.default_rng(self.seed if seed is None else seed)

    def _call(self, what: str, fn, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Exception as err:  # noqa: BLE001 - FMPy raises FMICallException and OSError: one line naming the FMU
            raise PlantError(f"plant: the FMU {self.path.name} failed in {what} at t = {getattr(self, '_t', 0.0):g} s "
                             f"({' '.join(str(err).split())[:160]})") from None

    # -- one sample ---------------------------------------------------------------------
    def true_output(self) -> float:
        """The FMU's output variable, before the sensor's noise, range and resolution."""
        if self._fmu is None:
            self.reset()
        self._call("getting the output", self._read)
        return float(self._y_buf[0])

    def output(self) -> float:
        y = self.true_output()
        if self.noise_std:
            y += self.noise_std * self._rng.standard_normal()
        if self.output_range is not None:
            y = min(max(y, self.output_range[0]), self.output_range[1])
            if self.output_quantum:
                y = self.output_range[0] + self.output_quantum * round((y - self.output_range[0]) / self.output_quantum)
        return y

    def _clip(self, u: float) -> float:
        if self.input_limits is None:
            return u
        lo, hi = self.input_limits
        u = min(max(u, lo), hi)
        if self.input_quantum:
            u = lo + self.input_quantum * round((u - lo) / self.input_quantum)
        return u

    def apply(self, u: float) -> float:
        applied = self._clip(float(u))
        ua = applied
        if self.input_delay:
            self._pending.append(applied)
            ua = self._pending.pop(0)
        if self._fmu is None:
            self.reset()
        if not math.isfinite(ua):
            raise PlantError(f"plant: the input to the FMU {self.path.name} is not finite at t = {self._t:g} s")
        self._u_buf[0] = ua
        self._call("setting the input", self._write)
        self._call("DoStep", self._fmu.doStep, currentCommunicationPoint=self._t,
                   communicationStepSize=self.sample_time)
        self._t += self.sample_time
        return applied

    @property
    def input_range(self) -> tuple[float, float] | None:
        return self.input_limits

    def __getstate__(self) -> dict[str, Any]:  # (a sweep's worker builds its own instance)
        state = {k: v for k, v in self.__dict__.items() if k not in _PER_INSTANCE}
        state["_fmu"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._rng = np.random.default_rng(self.seed)


#: What an FMUPlant holds of its FMU's instance (not pickled: a sweep's worker instantiates its own).
_PER_INSTANCE = ("_fmu", "_finalizer", "_rng", "_set", "_read", "_write", "_y_buf", "_u_buf")


def _release(fmu: Any, folder: str) -> None:
    try:
        fmu.terminate()
        fmu.freeInstance()
    except Exception:  # noqa: BLE001 - at exit, an FMU that cannot terminate is freed with its folder anyway
        pass
    shutil.rmtree(folder, ignore_errors=True)


def _fmu_file(path: Any) -> Path:
    if isinstance(path, str) and path.startswith("example:"):
        from plants.fmus import example

        name, _, version = path.split(":", 1)[1].partition(":")
        if version not in ("", "fmi2", "fmi3"):
            raise ConfigError("path", f"{path!r}: the version is fmi2 or fmi3 (example:{name}:fmi3)")
        try:
            return example(name, 3 if version == "fmi3" else 2)
        except ConfigError as err:
            raise ConfigError("path", err.message) from None
    file = Path(checks.text(path, "path")).expanduser()
    if not file.is_file():
        raise ConfigError("path", f"{file} does not exist (an .fmu file, or example:dc_motor, example:tank)")
    return file.resolve()


def _unit(variable: Any, expected: str | None, key: str) -> str:
    declared = variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None) or ""
    if expected is not None and str(expected) != declared:
        raise ConfigError(key, f"the FMU declares {variable.name} in {declared or 'no unit'!r}, not {expected!r}")
    return declared


def _quantum(bits: Any, span: tuple[float, float] | None, key: str, range_key: str) -> float | None:
    bits = checks.whole(bits, key, 0, 32, unit="bits")
    if not bits:
        return None
    if span is None:
        raise ConfigError(key, f"a resolution in bits needs {range_key}")
    return (span[1] - span[0]) / (2 ** bits - 1)

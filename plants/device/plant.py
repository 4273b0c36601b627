"""A live plant behind a transport, paced in real time, with limits that are always on.

One sample k (the order of every plant): wait for the tick t₀ + k·T, measure y(k), the loop
computes u(k), apply it. The safety layer, in that order:

* **input limits** (required) clip u, then the **rate limit** bounds |u(k) − u(k−1)| / T;
* **output limits**: a y outside them aborts the run;
* the **watchdog**: a reply that does not come within ``watchdog_s`` (default half a sample time:
  each of a sample's two requests gets half the period)
  aborts the run;
* **deadlines**: a sample whose input is applied after the next tick is a miss; more than
  ``max_late_in_row`` in a row abort the run, and more than ``max_deadline_misses`` of a run fail it;
* on every abort, error, Ctrl-C and at the end of every run the input goes to ``safe_input``.

Every exchange is written to the session log (``device.csv`` in the run folder) as it happens, so
no sample is lost whatever stops the run; the loop keeps its own samples up to the stop for
``experiment.csv``.
"""

from __future__ import annotations

import contextlib
import math
import time
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from methods.core import checks
from methods.core.errors import ConfigError, PlantError
from plants.base import Plant
from plants.device.links import Link, OPCUALink, SerialLink

__all__ = ["DevicePlant"]


class DevicePlant(Plant):
    """A plant on the other side of a serial line or an OPC UA server (each loop a real experiment).

    Parameters
    ----------
    url : str
        ``socket://host:port``, ``/dev/ttyUSB0``, ``rfc2217://…`` (serial) or ``opc.tcp://…`` (OPC UA).
    sample_time : float
        The loop's period, s: the pacer's tick.
    input_limits : [lo, hi]
        The range u is clipped to (required: limits are always on).
    safe_input : float
        The input applied on every fault, on Ctrl-C and between runs (within ``input_limits``).
    transport : {"serial", "opcua"}
    rate_limit : float or None
        Largest |du/dt| in input units per second.
    output_limits : [lo, hi] or None
        An output outside them aborts the run.
    watchdog_s : float or None
        Longest wait for a reply (None: half a sample time, so that a silent device gets the safe
        input within one period of the request it did not answer).
    max_deadline_misses : float
        Largest fraction of a run's samples that may miss their deadline.
    max_late_in_row : int
        Misses in a row that abort the run (the loop cannot keep up).
    reset : {"command", "rest"}
        How each run starts: the device's RESET, or ``rest_s`` seconds at the safe input.
    rest_s : float
    input_node, output_node : str or None
        The OPC UA node ids (``ns=2;s=u``).
    applied_node : str or None
        An OPC UA node with the input the actuator really applied (its resolution), read after each
        write; None: the value written is recorded.
    baudrate : int
        Of a real serial port.
    input_unit, output_unit, name : str
    """

    simulated = False

    def __init__(self, url: str, sample_time: float, input_limits: Sequence[float] | None,
                 safe_input: float = 0.0, transport: str = "serial", rate_limit: float | None = None,
                 output_limits: Sequence[float] | None = None, watchdog_s: float | None = None,
                 max_deadline_misses: float = 0.01, max_late_in_row: int = 10, reset: str = "command",
                 rest_s: float = 0.0, input_node: str | None = None, output_node: str | None = None,
                 applied_node: str | None = None, baudrate: int = 115200, input_unit: str = "",
                 output_unit: str = "", name: str = "device",
                 seed: int | None = 0):
        self.url = checks.text(url, "url")
        self.sample_time = checks.positive(sample_time, "sample_time", unit="seconds")
        if input_limits is None:
            raise ConfigError("input_limits", "a device needs its input limits [lo, hi]: they are always on")
        self.input_limits = checks.limits(input_limits, "input_limits")
        self.safe_input = checks.number(safe_input, "safe_input")
        if not self.input_limits[0] <= self.safe_input <= self.input_limits[1]:
            raise ConfigError("safe_input", f"{self.safe_input} is outside input_limits {list(self.input_limits)}")
        self.transport = checks.choice(transport, "transport", ("serial", "opcua"))
        self.rate_limit = checks.optional(checks.positive, rate_limit, "rate_limit")
        self.output_limits = checks.optional(checks.limits, output_limits, "output_limits")
        self.watchdog_s = checks.optional(checks.positive, watchdog_s, "watchdog_s", unit="seconds") or \
            self.sample_time / 2
        self.max_deadline_misses = checks.number(max_deadline_misses, "max_deadline_misses", 0.0, 1.0)
        self.max_late_in_row = checks.whole(max_late_in_row, "max_late_in_row", 1)
        self.reset_by = checks.choice(reset, "reset", ("command", "rest"))
        self.rest_s = checks.nonnegative(rest_s, "rest_s", unit="seconds")
        self.baudrate = checks.whole(baudrate, "baudrate", 1)
        self._link_args: tuple[Any, ...] = (input_node or "", output_node or "", applied_node)
        if self.transport == "opcua":
            OPCUALink(self.url, self.watchdog_s, *self._link_args)  # (checks the node keys now)
        self.input_unit, self.output_unit, self.name = str(input_unit), str(output_unit), str(name)
        self.seed = seed  # (a device's noise is its own: the seed is not sent)
        self._link: Link | None = None  # (connected at the first reset: composing and acquire.dry_run touch nothing)
        self._log: TextIO | None = None
        self._run = 0
        self._k = 0
        self._t0 = self._t_session = 0.0  # (set when it connects)
        self._u_prev = self.safe_input
        self.stats = {"samples": 0, "deadline_misses": 0, "min_slack_ms": math.inf}
        self._held = False  # (the safe input applied and acknowledged since the last sample's input)
        self._run_misses = self._in_row = 0

    # -- connection, log and runs -----------------------------------------------------------
    def _connect(self) -> None:
        link: Link = SerialLink(self.url, self.watchdog_s, self.baudrate) if self.transport == "serial" else \
            OPCUALink(self.url, self.watchdog_s, *self._link_args)
        name, ts = link.open()
        self._link = link
        self._t_session = time.perf_counter()
        self._finalizer = weakref.finalize(self, _shutdown, link, self.safe_input)
        if ts and not math.isclose(ts, self.sample_time, rel_tol=1e-9):
            self.close()
            raise ConfigError("plant.sample_time", f"the device {name} at {self.url} runs at {ts:g} s, "
                                                   f"not {self.sample_time:g}")

    def record_to(self, path: Path) -> None:
        """Write every exchange with the device to ``path`` (CSV, one line per event, flushed as written)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(path, "a", buffering=1)  # noqa: SIM115 - kept open for the session, closed by close()
        if self._log.tell() == 0:
            self._log.write("run,k,t_s,y,u,u_applied,late_ms,event\n")

    def _note(self, y: float | str = "", u: float | str = "", applied: float | str = "", late: float | str = "",
              event: str = "") -> None:
        if self._log is not None:
            t = time.perf_counter() - self._t_session
            self._log.write(f"{self._run},{self._k},{t:.6f},{y},{u},{applied},{late},{event}\n")

    def reset(self, seed: int | None = None) -> None:
        """Start a run: connect if needed, the safe input, then the device's RESET (or ``rest_s`` at rest)."""
        if self._link is None:
            self._connect()
        self.hold_safe("start of a run")
        if self.reset_by == "command":
            if not self._link.reset():
                raise ConfigError("plant.reset", f"the device at {self.url} does not support RESET: use "
                                                 "plant.reset=rest with plant.rest_s")
        elif self.rest_s:
            time.sleep(self.rest_s)
        self._run += 1
        self._k = 0
        self._u_prev = self.safe_input
        self._run_misses = self._in_row = 0
        self._t0 = time.perf_counter() + self.sample_time  # (the first tick one period from now)

    # -- one sample --------------------------------------------------------------------------
    def output(self) -> float:
        if self._link is None:
            self.reset()
        tick = self._t0 + self._k * self.sample_time
        wait = tick - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        try:
            y = self._link.measure()
        except PlantError as err:
            self._abort(str(err).removeprefix("plant: "), "watchdog_s")
        self._y = y
        if not math.isfinite(y):
            self._abort(f"the device measured y = {y} at sample {self._k}", "output_limits")
        if self.output_limits is not None and not self.output_limits[0] <= y <= self.output_limits[1]:
            unit = f" {self.output_unit}" if self.output_unit else ""
            self._abort(f"y = {y:g}{unit} at t = {self._k * self.sample_time:g} s is outside "
                        f"{list(self.output_limits)}", "output_limits")
        return y

    def apply(self, u: float) -> float:
        u = float(u)
        if not math.isfinite(u):
            self._abort(f"the controller asked for u = {u} at sample {self._k}", "input_limits")
        lo, hi = self.input_limits
        v = min(max(u, lo), hi)
        if self.rate_limit is not None:
            step = self.rate_limit * self.sample_time
            v = min(max(v, self._u_prev - step), self._u_prev + step)
        self._held = False
        try:
            applied = self._link.apply(v)
        except PlantError as err:
            self._abort(str(err).removeprefix("plant: "), "watchdog_s")
        late = time.perf_counter() - (self._t0 + (self._k + 1) * self.sample_time)
        missed = late > 0
        self._note(self._y, u, applied, f"{max(late, 0) * 1e3:.3f}", "late" if missed else "")
        self.stats["samples"] += 1
        self.stats["min_slack_ms"] = min(self.stats["min_slack_ms"], -late * 1e3)  # (time to spare before the tick)
        if missed:
            self.stats["deadline_misses"] += 1
            self._run_misses += 1
            self._in_row += 1
            if self._in_row >= self.max_late_in_row:
                self._abort(f"{self._in_row} samples in a row missed their deadline: the loop cannot keep up with "
                            f"sample_time = {self.sample_time:g} s", "max_late_in_row")
        else:
            self._in_row = 0
        self._u_prev = v
        self._k += 1
        return applied

    # -- safety ------------------------------------------------------------------------------
    def hold_safe(self, why: str = "") -> None:
        """Apply the safe input now, unless the device has acknowledged it since the last sample (a
        device that does not answer: tried each time it is asked)."""
        if self._link is None or self._held:
            return
        try:
            self._link.apply(self.safe_input)
            self._held = True
            self._note(u=self.safe_input, applied=self.safe_input, event=f"safe input ({why})" if why else "safe input")
        except PlantError as err:
            self._note(u=self.safe_input, event=f"safe input not acknowledged ({why}): {err}")
        self._u_prev = self.safe_input

    def _abort(self, reason: str, key: str) -> None:
        self.hold_safe(reason)
        self._note(event=f"abort: {reason}")
        raise PlantError(f"plant.{key}: {reason}; the input went to the safe value {self.safe_input:g}")

    def finish(self) -> None:
        """The end of a run: the safe input, then the run's deadline misses judged."""
        self.hold_safe("end of a run")
        if self._k and self._run_misses / self._k > self.max_deadline_misses:
            raise PlantError(f"plant.max_deadline_misses: {self._run_misses} of {self._k} samples "
                             f"({100 * self._run_misses / self._k:.3g} %) missed their deadline, above "
                             f"{100 * self.max_deadline_misses:g} %")

    def run_metrics(self) -> dict[str, float]:
        n, slack = self.stats["samples"], float(self.stats["min_slack_ms"])
        return {"device_samples": float(n), "deadline_misses": float(self.stats["deadline_misses"]),
                "deadline_miss_pct": 100.0 * self.stats["deadline_misses"] / n if n else 0.0,
                "max_late_ms": max(0.0, -slack) if n else 0.0, **({"min_slack_ms": slack} if n else {})}

    @property
    def input_range(self) -> tuple[float, float]:
        return self.input_limits

    @property
    def where(self) -> str:
        return f"{self.name} at {self.url}"

    def limits_text(self) -> list[str]:
        unit = self.input_unit or "units"
        return [f"input limits {list(self.input_limits)}",
                f"rate limit {self.rate_limit:g} {unit}/s" if self.rate_limit else "no rate limit",
                f"output limits {list(self.output_limits)}" if self.output_limits else "no output limits",
                f"safe input {self.safe_input:g}", f"watchdog {self.watchdog_s * 1e3:g} ms",
                f"at most {100 * self.max_deadline_misses:g} % of deadlines missed"]

    def close(self) -> None:
        """The safe input, then disconnect; the session log is closed."""
        if self._link is not None:
            self.hold_safe("close")
            self._link.close()
            self._link = None
            self._finalizer.detach()
        if self._log is not None:
            self._log.close()
            self._log = None


def _shutdown(link: Link, safe: float) -> None:
    with contextlib.suppress(Exception):  # (at exit: a device that does not answer is left with what it has)
        link.apply(safe)
    link.close()

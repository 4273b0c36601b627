"""The transports of ``plant=device``: a serial line through pyserial (any of its URLs:
``/dev/ttyUSB0``, ``socket://host:port``, ``rfc2217://host:port``) speaking
:mod:`plants.device.protocol`, and OPC UA through asyncua (read the output node, write the input node).

A link answers within its ``timeout`` or raises :class:`~methods.core.errors.PlantError`: the
watchdog of :class:`~plants.device.plant.DevicePlant`.
"""

from __future__ import annotations

import contextlib
import functools
import time
from typing import Any

from methods.core.errors import ConfigError, PlantError
from plants.device.protocol import Reply, parse_reply, request

__all__ = ["Link", "OPCUALink", "SerialLink", "opcua_double"]


def opcua_double(ua: Any, value: float) -> Any:
    """An OPC UA Double value (asyncua's ``ua`` module passed in: its caller imports it once, not per sample)."""
    return ua.DataValue(ua.Variant(float(value), ua.VariantType.Double))


class Link:
    """What a device plant needs of its transport."""

    url: str

    def open(self) -> tuple[str, float]:
        """Connect; the device's name and sample time in s (0: it does not say)."""
        raise NotImplementedError

    def measure(self) -> float:
        raise NotImplementedError

    def apply(self, u: float) -> float:
        """Write u; the input the device applied."""
        raise NotImplementedError

    def reset(self) -> bool:
        """Ask the device back to its initial state; False if it cannot."""
        return False

    def close(self) -> None:
        """Disconnect (never raises)."""


class SerialLink(Link):
    """The line protocol over pyserial's ``serial_for_url``."""

    def __init__(self, url: str, timeout: float, baudrate: int = 115200):
        self.url, self.timeout, self.baudrate = url, timeout, baudrate
        self._port: Any = None
        self._seq = 0

    def open(self) -> tuple[str, float]:
        import serial

        try:
            self._port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=self.timeout,
                                               write_timeout=self.timeout)
        except (serial.SerialException, ValueError, OSError) as err:
            raise ConfigError("plant.url", f"cannot open {self.url}: {' '.join(str(err).split())[:160]}") from None
        sock = getattr(self._port, "_socket", None)  # (socket://: pyserial leaves Nagle on, and a request that
        if sock is not None:  # follows an unanswered one would wait for the delayed ACK, 40 ms on Linux)
            import socket

            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        reply = self._ask("ID?")
        if len(reply.fields) < 2:
            raise PlantError(f"plant: {self.url} answered ID? with {' '.join(reply.fields)!r}, not '<name> <ts>'")
        return reply.fields[0], float(reply.fields[1])

    def _ask(self, command: str, value: float | None = None, refusal: bool = False) -> Reply:
        """The device's reply to one request (``refusal``: an ``ERR`` reply is returned, not raised)."""
        import serial

        self._seq += 1
        seq = self._seq
        deadline = time.perf_counter() + self.timeout
        try:
            self._port.write(request(command, seq, value))
            while True:
                self._port.timeout = max(deadline - time.perf_counter(), 1e-4)
                line = self._port.readline()
                reply = parse_reply(line) if line.endswith(b"\n") else None
                if reply is not None and reply.seq == seq:
                    if reply.kind == "ERR" and not refusal:
                        raise PlantError(f"plant: the device refused {command}: {' '.join(reply.fields)}")
                    return reply
                if time.perf_counter() >= deadline:  # (a stale reply, a cut or garbled line: keep reading until then)
                    raise PlantError(f"plant: {self.url} did not answer {command} within {self.timeout * 1e3:g} ms "
                                     "(plant.watchdog_s)")
        except (serial.SerialException, OSError) as err:
            raise PlantError(f"plant: the link to {self.url} failed ({' '.join(str(err).split())[:120]})") from None

    def measure(self) -> float:
        reply = self._ask("Y?")
        if reply.kind != "Y":
            raise PlantError(f"plant: the device answered Y? with {reply.kind}")
        return reply.number()

    def apply(self, u: float) -> float:
        reply = self._ask("U", u)
        return reply.number() if reply.fields else u

    def reset(self) -> bool:
        return self._ask("RESET", refusal=True).kind != "ERR"

    def close(self) -> None:
        if self._port is not None:
            with contextlib.suppress(Exception):  # (closing a broken port: nothing more to do)
                self._port.close()
            self._port = None


class OPCUALink(Link):
    """OPC UA through asyncua's synchronous client: the output node read, the input node written."""

    def __init__(self, url: str, timeout: float, input_node: str, output_node: str, applied_node: str | None = None):
        if not input_node or not output_node:
            raise ConfigError("input_node" if not input_node else "output_node",
                              "an OPC UA device needs its input and output node ids (e.g. ns=2;s=u)")
        self.url, self.timeout, self.input_node, self.output_node = url, timeout, input_node, output_node
        self.applied_node = applied_node  # (a node with the input the actuator applied; None: the written value)
        self._client: Any = None
        self._applied: Any = None

    def open(self) -> tuple[str, float]:
        import logging

        from asyncua import ua
        from asyncua.sync import Client

        logging.getLogger("asyncua").setLevel(logging.ERROR)  # (its notices on session timeouts are not the user's)
        client = Client(self.url, timeout=max(self.timeout, 0.05))
        try:
            client.connect()
        except Exception as err:  # noqa: BLE001 - asyncua raises many types: one line naming the URL
            why = " ".join(str(err).split())[:160] or type(err).__name__
            raise ConfigError("plant.url", f"cannot connect to {self.url}: {why}") from None
        self._client = client
        self._double = functools.partial(opcua_double, ua)
        try:
            self._u, self._y = client.get_node(self.input_node), client.get_node(self.output_node)
            name = str(self._y.read_browse_name().Name)
            if self.applied_node:
                self._applied = client.get_node(self.applied_node)
                self._applied.read_browse_name()
        except Exception as err:  # noqa: BLE001 - asyncua's browse errors are of many types: one line naming the node
            self.close()
            nodes = ", ".join(str(n) for n in (self.output_node, self.input_node, self.applied_node) if n)
            raise ConfigError("plant.output_node", f"one of {nodes} is not a node of {self.url} "
                                                   f"({' '.join(str(err).split())[:120]})") from None
        return name, 0.0

    def _call(self, what: str, fn) -> Any:
        try:
            return fn()
        except Exception as err:  # noqa: BLE001 - a timeout or a broken session: the watchdog's fault
            raise PlantError(f"plant: {self.url} did not answer {what} within {self.timeout * 1e3:g} ms "
                             f"(plant.watchdog_s; {type(err).__name__})") from None

    def measure(self) -> float:
        return float(self._call("a read of " + self.output_node, self._y.read_value))

    def reset(self) -> bool:
        """Call the method ``reset`` of the output node's object, where it has one (the emulator's does)."""
        try:
            parent = self._y.get_parent()
            method = next((m for m in parent.get_methods() if m.read_browse_name().Name == "reset"), None)
        except Exception:  # noqa: BLE001 - a server that cannot browse: no reset method
            return False
        if method is None:
            return False
        self._call("the method reset", lambda: parent.call_method(method))
        return True

    def apply(self, u: float) -> float:
        self._call("a write of " + self.input_node, lambda: self._u.write_value(self._double(u)))
        if self._applied is None:
            return float(u)
        return float(self._call("a read of " + str(self.applied_node), self._applied.read_value))

    def close(self) -> None:
        if self._client is not None:
            with contextlib.suppress(Exception):  # (a dead server: nothing more to do)
                self._client.disconnect()
            self._client = None

"""The emulator's OPC UA server (asyncua): the plant as nodes ``y`` (read), ``u`` (write) and
``u_applied`` (the input the actuator applied) of an object ``plant``, in namespace
``urn:ddtune:emulator`` (index 2: ``ns=2;s=y``, ``ns=2;s=u``, ``ns=2;s=u_applied``), with a
method ``reset``.

Lock step, as on the line protocol: a write of ``u`` applies it and advances one sample, and
``y`` then holds the new measurement. Latency delays the write's response; ``stop_after`` inputs
on, writes are never answered (the host's watchdog fires).
"""

from __future__ import annotations

import asyncio
import functools
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from plants.base import Plant
from plants.device.links import opcua_double
from plants.emulate.server import Emulation, Faults

__all__ = ["OPCUAServer"]

NAMESPACE = "urn:ddtune:emulator"


class OPCUAServer(Emulation):
    """Serve ``plant`` at ``url`` (``opc.tcp://HOST:PORT/``; port 0 is not allowed by OPC UA servers)."""

    def __init__(self, plant: Plant, url: str, faults: Faults | None = None, log: Path | None = None):
        where = urlparse(url)
        if where.scheme != "opc.tcp" or not where.port:
            from methods.core.errors import ConfigError

            raise ConfigError("--opcua", f"{url} is not opc.tcp://HOST:PORT/")
        super().__init__(plant, faults, log)
        self.url = url
        self._quit = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None

    def serve_forever(self, on_ready: Callable[[], None] = lambda: None) -> None:
        """Serve until :meth:`shutdown`; ``on_ready`` is called once the endpoint listens."""
        asyncio.run(self._main(on_ready))

    def shutdown(self) -> None:
        self._quit.set()
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._stop.set)

    async def _main(self, on_ready: Callable[[], None]) -> None:
        import logging

        from asyncua import Server, ua
        from asyncua.common.callback import CallbackType

        logging.getLogger("asyncua").setLevel(logging.ERROR)  # (an open endpoint on loopback: no security notices)
        double = functools.partial(opcua_double, ua)

        server = Server()
        await server.init()
        server.set_endpoint(self.url)
        server.set_server_name(f"ddtune emulator: {self.plant.name}")
        idx = await server.register_namespace(NAMESPACE)
        obj = await server.nodes.objects.add_object(ua.NodeId("plant", idx), "plant")
        self.plant.reset(self._next_seed())
        y = await obj.add_variable(ua.NodeId("y", idx), "y", float(self.plant.output()), ua.VariantType.Double)
        u = await obj.add_variable(ua.NodeId("u", idx), "u", 0.0, ua.VariantType.Double)
        await u.set_writable()
        applied = await obj.add_variable(ua.NodeId("u_applied", idx), "u_applied", 0.0, ua.VariantType.Double)

        async def reset(parent: Any) -> list[Any]:
            self._note("RESET", "", None)
            self.plant.reset(self._next_seed())
            await server.write_attribute_value(y.nodeid, double(self.plant.output()))
            return []

        await obj.add_method(ua.NodeId("reset", idx), "reset", reset, [], [])

        async def written(event: Any, dispatcher: Any) -> None:
            for item in event.request_params.NodesToWrite:
                if item.NodeId != u.nodeid:
                    continue
                value = float(item.Value.Value.Value)
                self._note("U", "", value)
                if self.faults.stop_after and self._inputs >= self.faults.stop_after:
                    await asyncio.sleep(3600)  # (a device that stopped answering)
                done = self.plant.apply(value)  # (lock step: one sample on)
                self._inputs += 1
                await server.write_attribute_value(applied.nodeid, double(done))
                await server.write_attribute_value(y.nodeid, double(self.plant.output()))
                delay = self._delay()
                if delay > 0:
                    await asyncio.sleep(delay)

        server.subscribe_server_callback(CallbackType.PostWrite, written)
        self._loop, self._stop = asyncio.get_running_loop(), asyncio.Event()
        if self._quit.is_set():  # (shut down while it was starting)
            return
        async with server:
            on_ready()
            await self._stop.wait()

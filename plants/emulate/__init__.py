"""Emulators: any simulated plant served as a live device, in lock step with its host.

The device advances one sample each time the host applies an input, so a session against the
emulator gives the simulator's numbers whatever the host's timing; latency, jitter, dropped
replies and a device that stops answering are injected on request (:class:`Faults`), each from
its own random stream. The command ``ddtune-emulate plant=dc_motor --serial socket://127.0.0.1:0``
(:mod:`pipeline.tools.emulate`, which composes the plant as a run does) serves the line protocol
of :mod:`plants.device.protocol` on TCP (pyserial's ``socket://`` URL on the host's side);
``--opcua opc.tcp://127.0.0.1:4840/`` serves OPC UA nodes ``y``, ``u`` and ``u_applied``.
"""

from plants.emulate.server import Faults, LineServer

__all__ = ["Faults", "LineServer"]

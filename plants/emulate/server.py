"""The emulator's line-protocol server (TCP, one host at a time) and its fault injection."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from plants.base import Plant
from plants.device.protocol import parse_request

__all__ = ["Emulation", "Faults", "LineServer"]


@dataclass(frozen=True)
class Faults:
    """What goes wrong on the emulated line.

    Attributes
    ----------
    latency_ms, jitter_ms : float
        Each reply is delayed by ``latency_ms`` plus a uniform draw in [0, ``jitter_ms``].
    drop : float
        Probability that a reply is never sent.
    burst_after, burst : int
        After ``burst_after`` inputs, the next ``burst`` replies are not sent (0: no burst).
    stop_after : int
        After this many inputs the device answers nothing more (0: never).
    seed : int
        Seed of the plant's noise and of the faults (separate streams).
    """

    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    drop: float = 0.0
    burst_after: int = 0
    burst: int = 0
    stop_after: int = 0
    seed: int = 0


class Emulation:
    """What both servers share: the plant with its reset seeds, the faults with their own stream, and
    the log of every request received, written as it arrives (CSV: t_s, the wall-clock time in
    seconds since the epoch, comparable across processes; command; seq; value)."""

    def __init__(self, plant: Plant, faults: Faults | None, log: Path | None):
        self.plant, self.faults = plant, faults or Faults()
        plant_seq, fault_seq = np.random.SeedSequence(self.faults.seed).spawn(2)
        self._plant_seeds = plant_seq
        self._rng = np.random.default_rng(fault_seq)
        self._log: TextIO | None = open(log, "w", buffering=1) if log else None  # noqa: SIM115 - the server's life
        if self._log:
            self._log.write("t_s,command,seq,value\n")
        self._inputs = 0
        self.requests = 0  # (every request received, answered or not)

    def _next_seed(self) -> int:
        """The noise seed of the plant's next run (a RESET): a fresh one each time, as a real device's."""
        return int(self._plant_seeds.spawn(1)[0].generate_state(1)[0])

    def _note(self, command: str, seq: int | str, value: float | str | None) -> None:
        self.requests += 1
        if self._log:
            self._log.write(f"{time.time():.6f},{command},{seq},{'' if value is None else value}\n")

    def _delay(self) -> float:
        """The reply's delay in seconds: latency plus a draw of the jitter."""
        f = self.faults
        return (f.latency_ms + (f.jitter_ms * self._rng.random() if f.jitter_ms else 0.0)) / 1e3


class LineServer(Emulation):
    """Serve ``plant`` on ``host:port`` (0: a free port) with the line protocol, in lock step."""

    def __init__(self, plant: Plant, host: str = "127.0.0.1", port: int = 0, faults: Faults | None = None,
                 log: Path | None = None):
        super().__init__(plant, faults, log)
        self._sock = socket.create_server((host, port))
        self.address = self._sock.getsockname()[:2]
        self._dropping = 0
        self._stop = threading.Event()
        self.plant.reset(self._next_seed())

    @property
    def url(self) -> str:
        return f"socket://{self.address[0]}:{self.address[1]}"

    def serve_forever(self, on_ready: Callable[[], None] = lambda: None) -> None:
        """Serve one host at a time until :meth:`shutdown`; ``on_ready`` is called first (it listens already)."""
        self._sock.settimeout(0.2)
        on_ready()
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:  # (shut down)
                return
            with conn:
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._session(conn)

    def shutdown(self) -> None:
        self._stop.set()
        self._sock.close()

    def _session(self, conn: socket.socket) -> None:
        buf = b""
        conn.settimeout(0.2)
        while not self._stop.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                reply = self._answer(line)
                if reply is not None:
                    try:
                        conn.sendall(reply)
                    except OSError:
                        return

    def _answer(self, line: bytes) -> bytes | None:
        req = parse_request(line)
        if req is None:
            return b"ERR 0 not a request\n"
        command, seq, value = req
        self._note(command, seq, value)
        f = self.faults
        if f.stop_after and self._inputs >= f.stop_after:
            return None
        if command == "ID?":
            text = f"ID {seq} {self.plant.name} {self.plant.sample_time!r}"
        elif command == "Y?":
            text = f"Y {seq} {self.plant.output()!r}"
        elif command == "RESET":
            self.plant.reset(self._next_seed())
            text = f"OK {seq}"
        else:
            applied = self.plant.apply(float(value))  # (lock step: one sample on)
            self._inputs += 1
            if f.burst and self._inputs == f.burst_after:
                self._dropping = f.burst
            text = f"OK {seq} {applied!r}"
        if self._dropping:
            self._dropping -= 1
            return None
        if f.drop and self._rng.random() < f.drop:
            return None
        delay = self._delay()
        if delay > 0:
            time.sleep(delay)
        return (text + "\n").encode("ascii")

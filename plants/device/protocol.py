"""The line protocol of ``plant=device`` over a serial line (or a TCP socket through pyserial's URLs).

ASCII lines ending in ``\\n``; the host asks, the device answers once. Every request carries a
sequence number that its reply repeats, so a late reply is never taken for the next one.

===================  ============================  ==============================================
host sends           device answers                meaning
===================  ============================  ==============================================
``ID? <seq>``        ``ID <seq> <name> <ts>``      who it is, and its sample time in s (0: free)
``Y? <seq>``         ``Y <seq> <y>``               measure the output now
``U <seq> <u>``      ``OK <seq> <u_applied>``      apply the input (a lock-step device: and
                                                   advance one sample)
``RESET <seq>``      ``OK <seq>``                  back to the initial state (a device that
                                                   cannot: ``ERR <seq> unsupported``)
===================  ============================  ==============================================

Any request may be answered ``ERR <seq> <message>``. Numbers are decimal floats (``repr``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Reply", "parse_reply", "parse_request", "request"]

COMMANDS = ("ID?", "Y?", "U", "RESET")


def request(command: str, seq: int, value: float | None = None) -> bytes:
    """One request line: ``U 17 1.25\\n``."""
    return (f"{command} {seq}" + ("" if value is None else f" {value!r}") + "\n").encode("ascii")


@dataclass(frozen=True)
class Reply:
    """A parsed reply: its kind (ID, Y, OK or ERR), sequence number and fields."""

    kind: str
    seq: int
    fields: tuple[str, ...]

    def number(self, i: int = 0) -> float:
        return float(self.fields[i])


def parse_reply(line: bytes) -> Reply | None:
    """A reply line, or None for a line that is not one (garbled, cut, empty)."""
    try:
        parts = line.decode("ascii").split()
        if len(parts) < 2 or parts[0] not in ("ID", "Y", "OK", "ERR"):
            return None
        reply = Reply(parts[0], int(parts[1]), tuple(parts[2:]))
        if reply.kind == "Y":
            reply.number()
        return reply
    except (UnicodeDecodeError, ValueError, IndexError):
        return None


def parse_request(line: bytes) -> tuple[str, int, float | None] | None:
    """A request line as (command, seq, value), or None."""
    try:
        parts = line.decode("ascii").split()
        if len(parts) < 2 or parts[0] not in COMMANDS:
            return None
        value = float(parts[2]) if parts[0] == "U" else None
        return parts[0], int(parts[1]), value
    except (UnicodeDecodeError, ValueError, IndexError):
        return None

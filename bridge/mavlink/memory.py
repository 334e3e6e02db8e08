"""An in-memory MAVLink connection pair: real MAVLink bytes, no sockets, no threads.

``memory_pair()`` returns two connected pymavlink ``mavfile`` ends. Bytes one end writes are
readable on the other at once and in order, so whatever talks over them (the bridge's
``ArduSubLink``, the simulated autopilot) packs, signs, parses and checks CRCs exactly as on a
socket, while a simulation steps both sides on its own clock and stays deterministic. Reading
an end with nothing pending returns at once (``recv_msg()`` gives None).
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil


class MemoryConnection(mavutil.mavfile):  # type: ignore[misc]
    """One end of an in-memory pair: ``write`` appends to the peer's inbox, ``recv`` drains ours.

    Args:
        name: the end's address, as URLs name the others (``mem:NAME``).
        source_system: the MAVLink system id this end sends as.
        source_component: the MAVLink component id this end sends as.
    """

    def __init__(self, name: str, source_system: int, source_component: int) -> None:
        super().__init__(
            None,
            f"mem:{name}",
            source_system=source_system,
            source_component=source_component,
            input=False,
        )
        self.name = name
        self.inbox = bytearray()
        self.peer: MemoryConnection | None = None
        self.closed = False
        self.muted = False  # a fault: what this end writes is lost (a dead downlink)
        self.bytes_written = 0

    def recv(self, n: int | None = None) -> bytes:
        """Up to ``n`` pending bytes (all of them if None); empty when nothing is pending."""
        size = len(self.inbox) if n is None else min(n, len(self.inbox))
        data = bytes(self.inbox[:size])
        del self.inbox[:size]
        return data

    def write(self, buf: Any) -> None:
        """Deliver ``buf`` to the peer's inbox (dropped when muted or either end is closed)."""
        peer = self.peer
        if self.closed or self.muted or peer is None or peer.closed:
            return
        data = bytes(buf)
        peer.inbox.extend(data)
        self.bytes_written += len(data)

    def pending(self) -> int:
        """Bytes waiting to be read on this end."""
        return len(self.inbox)

    def close(self) -> None:
        """Close this end: nothing more is delivered to or from it."""
        self.closed = True
        self.inbox.clear()


def memory_pair(
    name: str = "sim",
    a_system: int = 1,
    a_component: int = 1,
    b_system: int = 255,
    b_component: int = 190,
) -> tuple[MemoryConnection, MemoryConnection]:
    """Two connected ends: ``a`` (default the autopilot, 1/1) and ``b`` (the GCS, 255/190).

    Raises:
        ValueError: when a system id is outside 1..255 or a component id outside 0..255.
    """
    for field, value, lo in (
        ("a_system", a_system, 1),
        ("a_component", a_component, 0),
        ("b_system", b_system, 1),
        ("b_component", b_component, 0),
    ):
        if not lo <= value <= 255:
            raise ValueError(f"memory_pair {field}: expected {lo}..255, found {value}")
    a = MemoryConnection(f"{name}/a", a_system, a_component)
    b = MemoryConnection(f"{name}/b", b_system, b_component)
    a.peer, b.peer = b, a
    return a, b

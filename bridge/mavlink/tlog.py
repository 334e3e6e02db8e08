"""``.tlog`` recording: every MAVLink message in and out, each after an 8-byte timestamp.

The format MAVProxy and QGroundControl write (big-endian uint64 microseconds since the Unix
epoch, then the raw packet), so pymavlink, MAVExplorer and this bridge's replay read it.
"""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path


class TlogWriter:
    """Append-only, thread-safe ``.tlog`` writer."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("ab")
        self._lock = threading.Lock()
        self.count = 0

    def write(self, packet: bytes, unix_time_s: float | None = None) -> None:
        """Record one packet with its (wall-clock) time."""
        t = time.time() if unix_time_s is None else unix_time_s
        usec = int(t * 1e6) & ~3
        with self._lock:
            if not self._f.closed:
                self._f.write(struct.pack(">Q", usec) + packet)
                self.count += 1

    def flush(self) -> None:
        """Push buffered records to the file."""
        with self._lock:
            if not self._f.closed:
                self._f.flush()

    def close(self) -> None:
        """Flush and close."""
        with self._lock:
            self._f.close()

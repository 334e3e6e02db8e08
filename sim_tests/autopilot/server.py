"""Serving a ``SimAutopilot`` on a real socket, in real time, from a background thread.

``start_sim_autopilot()`` is the in-process pair helper for tests and the runtime: it binds a
free loopback port, steps the autopilot at a fixed rate on the monotonic clock, and tells the
caller the URL a GCS (the bridge, MAVProxy) connects to.
"""

from __future__ import annotations

import contextlib
import errno
import math
import socket
import threading
import time
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink import mavutil

from fishaware.frames import FloatArray
from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.endpoint import SimAutopilot
from sim_tests.autopilot.failsafe import Fault
from sim_tests.autopilot.received import ReceivedCommand
from sim_tests.vehicle import SimVehicle, VehicleDynamicsConfig

if TYPE_CHECKING:
    from sim_tests.world import World


class _TcpServer(mavutil.mavtcpin):  # type: ignore[misc]
    """pymavlink's tcpin, but a closed peer frees the slot for the next client."""

    port: socket.socket | None  # the accepted client (pymavlink's untyped attribute)

    def recv(self, n: int | None = None) -> Any:
        had_peer = self.port is not None
        data = super().recv(n)
        if had_peer and self.port is not None and data == b"":
            try:
                peek = self.port.recv(1, socket.MSG_PEEK)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return data
                peek = b""
            if peek == b"":  # orderly shutdown by the peer
                self.port.close()
                self.port = None
                self.fd = self.listen.fileno()
        return data


class _UdpServer(mavutil.mavudp):  # type: ignore[misc]
    """pymavlink's udpin, with the reply addressing of a real vehicle's UDP server.

    Replies go to every address heard within ``peer_timeout_s`` and always to the one heard
    last (``latest_only``: to that one alone, as mavlink-router's server endpoint and
    ArduPilot's UDP server do). pymavlink's own ``write`` stops at the first socket error and,
    with a client timeout, may drop the live client and keep a dead one; here each address is
    sent to separately and only addresses older than the timeout are forgotten.
    """

    def __init__(
        self, device: str, peer_timeout_s: float = 3.0, latest_only: bool = False, **kw: Any
    ) -> None:
        super().__init__(device, input=True, **kw)
        self.peer_timeout_s = peer_timeout_s
        self.latest_only = latest_only
        self.latest: tuple[str, int] | None = None

    def recv(self, n: int | None = None) -> Any:
        try:
            data, addr = self.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return ""
            raise
        self.latest = addr
        self.clients.add(addr)
        self.clients_last_alive[addr] = time.monotonic()
        return data

    def peers(self) -> list[tuple[str, int]]:
        """The addresses replies go to now (forgetting those silent past the timeout)."""
        if self.latest is None:
            return []
        if self.latest_only:
            return [self.latest]
        cutoff = time.monotonic() - self.peer_timeout_s
        for addr in [a for a in self.clients if a != self.latest]:
            if self.clients_last_alive.get(addr, -math.inf) < cutoff:
                self.clients.discard(addr)
                self.clients_last_alive.pop(addr, None)
        return [self.latest, *(a for a in self.clients if a != self.latest)]

    def write(self, buf: bytes) -> None:
        for addr in self.peers():
            with contextlib.suppress(OSError):
                self.port.sendto(buf, addr)


def open_endpoint(
    url: str,
    sysid: int = 1,
    compid: int = 1,
    signing_key: bytes | None = None,
    udp_latest_only: bool = False,
) -> Any:
    """Open the autopilot's side of a link: ``udpin:``/``udpout:``/``tcpin:``/``tcp:`` URLs.

    Port 0 binds a free port (read it back with ``bound_port``). With ``signing_key`` (32
    bytes) outgoing messages are signed and unsigned or badly signed ones are dropped. With
    ``udp_latest_only`` a ``udpin:`` endpoint replies only to the address it heard last.
    """
    if url.startswith("tcpin:"):
        conn = _TcpServer(url[len("tcpin:") :], source_system=sysid, source_component=compid)
    elif url.startswith("udpin:"):
        conn = _UdpServer(
            url[len("udpin:") :],
            latest_only=udp_latest_only,
            source_system=sysid,
            source_component=compid,
        )
    else:
        conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=None)
    return conn


def bound_port(conn: Any) -> int:
    """The local port a listening endpoint is bound to."""
    sock = conn.listen if isinstance(conn, mavutil.mavtcpin) else conn.port
    return int(sock.getsockname()[1])


class AutopilotServer:
    """A ``SimAutopilot`` stepped in real time on its own thread (and its world, if any).

    With a ``world`` (whose ``vehicle`` the autopilot drives), each step moves the vehicle and
    then, every scenario ``dt_s``, ``world.step_environment``: fish and current advance in real
    time too, in the same order as the closed-loop simulation.

    Attributes:
        autopilot: the served autopilot (touch it only under ``lock`` while running).
        url: the URL the autopilot listens on (with the real port).
        client_url: the URL a GCS on this host uses to reach it.
        lock: held during every step.
    """

    def __init__(
        self,
        autopilot: SimAutopilot,
        url: str,
        rate_hz: float = 50.0,
        world: World | None = None,
    ) -> None:
        if world is not None and world.vehicle is not autopilot.vehicle:
            raise ValueError("AutopilotServer: the autopilot must drive world.vehicle")
        self.autopilot = autopilot
        self.world = world
        self.rate_hz = rate_hz
        self.overruns = 0
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._thread: threading.Thread | None = None
        conn = autopilot.connection
        scheme, _, rest = url.partition(":")
        host = rest.rsplit(":", 1)[0]
        if scheme in ("udpin", "tcpin"):
            port = bound_port(conn)
            self.url = f"{scheme}:{host}:{port}"
            self.client_url = f"{'udpout' if scheme == 'udpin' else 'tcp'}:{host}:{port}"
        else:
            self.url = url
            self.client_url = url.replace("udpout:", "udpin:", 1).replace("tcp:", "tcpin:", 1)

    def start(self) -> AutopilotServer:
        """Start stepping on a daemon thread."""
        self._thread = threading.Thread(target=self._run, name="sim-autopilot", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        last = time.monotonic()
        env_due_s = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if not self._paused.is_set():
                dt = min(now - last, 0.2)
                with self.lock:
                    self.autopilot.step(now, dt)
                    if self.world is not None:
                        env_due_s += dt
                        if env_due_s + 1e-9 >= self.world.cfg.dt_s:
                            self.world.step_environment(env_due_s)
                            env_due_s = 0.0
            last = now
            spare = period - (time.monotonic() - now)
            self.overruns += spare < 0.0
            time.sleep(max(0.0, spare))

    def pause(self) -> None:
        """Stop stepping and answering (as a frozen or unplugged vehicle would)."""
        self._paused.set()

    def resume(self) -> None:
        """Resume after ``pause``; messages queued on the socket meanwhile are then read."""
        self._paused.clear()

    def snapshot(self) -> dict[str, Any]:
        """A consistent copy of the vehicle and autopilot state."""
        with self.lock:
            ap = self.autopilot
            return {
                "position_m": ap.vehicle.position_m.copy(),
                "yaw_rad": ap.vehicle.yaw_rad,
                "yaw_rate_rad_s": ap.vehicle.yaw_rate_rad_s,
                "body_velocity_m_s": ap.vehicle.body_velocity_m_s.copy(),
                "world_velocity_m_s": ap.vehicle.world_velocity_m_s.copy(),
                "mode": ap.mode.name,
                "armed": ap.armed,
                "failsafe_gcs": ap.failsafe_gcs,
                "failsafe_pilot": ap.failsafe_pilot,
                "failsafe_critical": ap.failsafe.critical,
                "faults": sorted(f.value for f in ap.failsafe.faults),
                "counters": dict(ap.counters),
                "events": list(ap.events),
                "now_s": ap.now_s,
                "world_t_s": None if self.world is None else self.world.t_s,
                "nearest_fish_m": None if self.world is None else _nearest_fish_m(self.world),
                "current_m_s": ap.vehicle.current_m_s.copy(),
            }

    def set_fault(self, fault: Fault | str, active: bool = True) -> None:
        """``SimAutopilot.set_fault`` under the step lock."""
        with self.lock:
            self.autopilot.set_fault(fault, active)

    def received(
        self,
        kind: str | tuple[str, ...] | None = None,
        since_s: float = -math.inf,
        until_s: float = math.inf,
        src_system: int | None = None,
        src_component: int | None = None,
    ) -> list[ReceivedCommand]:
        """``SimAutopilot.received`` under the step lock (stamps: the server's monotonic clock)."""
        with self.lock:
            return self.autopilot.received(kind, since_s, until_s, src_system, src_component)

    def stop(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self.autopilot.connection is not None:
            self.autopilot.connection.close()

    def __enter__(self) -> AutopilotServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _nearest_fish_m(world: World) -> float:
    centres = world.school.centre_m
    if len(centres) == 0:
        return math.inf
    return float(np.min(np.linalg.norm(centres - world.vehicle.position_m, axis=1)))


def start_sim_autopilot(
    position_estimate: bool = True,
    url: str = "udpin:127.0.0.1:0",
    config: SimAutopilotConfig | None = None,
    vehicle: SimVehicle | None = None,
    start_position_m: FloatArray | None = None,
    signing_key: bytes | None = None,
    rate_hz: float = 50.0,
    udp_latest_only: bool = False,
    world: World | None = None,
) -> AutopilotServer:
    """Start a simulated ArduSub on ``url`` (default: a free UDP port on loopback).

    Returns the running server; connect a GCS to ``server.client_url`` and ``stop()`` it after.
    ``udp_latest_only``: on ``udpin:``, reply only to the address heard last (mavlink-router).
    ``world``: fly ``world.vehicle`` and step the world's fish and current in real time too.
    """
    cfg = config or SimAutopilotConfig()
    if world is not None:
        if vehicle is not None or start_position_m is not None:
            raise ValueError("start_sim_autopilot: give a world or a vehicle/start, not both")
        vehicle = world.vehicle
    if vehicle is None:
        start = np.array([0.0, 0.0, 5.0]) if start_position_m is None else start_position_m
        vehicle = SimVehicle(VehicleDynamicsConfig(), start)
    conn = open_endpoint(url, cfg.sysid, 1, signing_key, udp_latest_only)
    ap = SimAutopilot(vehicle, position_estimate, cfg, conn, boot_s=time.monotonic())
    return AutopilotServer(ap, url, rate_hz, world).start()


def read_signing_key(path: str | Path) -> bytes:
    """Load a MAVLink 2 signing key file (same formats as the bridge accepts)."""
    from bridge.mavlink.signing import load_signing_key

    return load_signing_key(path)

"""``ArduSubLink``: the bridge's MAVLink link to an ArduSub vehicle (or its simulator, or a log).

The link acts as the GCS (sysid 255): a 1 Hz HEARTBEAT, telemetry decoded into
``TelemetryState``, arm/disarm and mode changes confirmed by COMMAND_ACK and by the next
heartbeat. Velocity goes out as GUIDED setpoints or ALT_HOLD sticks in the mode ``engage()``
chose (``shared/ARDUSUB.md``), and a 10 Hz MANUAL_CONTROL keepalive feeds the pilot-input
failsafe, both only while engaged (``engagement.py``): once the vehicle is seen disarmed or in
another mode, or after ``disengage()``, the link is released and sends nothing but heartbeats
until the next ``engage()``. Nothing but heartbeats is sent unless the autopilot was heard
within ``link_timeout_s``. A URL ending in ``.tlog`` replays a recording through the same
receive path, read-only, on the log's clock.

Two ways to run it. Threaded (no ``driver``): a receiver thread and a sender thread, and
every wait blocks on a condition with a wall-clock timeout; for live vehicles. Driven (a
``driver`` function): no threads and no wall clock; the caller calls ``pump()`` (read what has
arrived, then the due heartbeat, keepalive and link check on the link's clock), and every wait
loops ``driver(); pump()`` until its condition holds or its timeout has passed on the link's
clock, so a seeded simulation over ``memory.memory_pair()`` reproduces byte for byte.

Link state has one source of truth, ``_update_link``: every reader (``status()``, the sender
thread at ``keepalive_hz``, each received message) runs the same transition, so a loss that
``status()`` shows is always counted and reported, and the first message after a loss brings
the link back at once. UDP sockets are never reopened: a datagram socket cannot die, and a new
one would have a new local port while the vehicle (mavlink-router, ArduSub's UDP server) keeps
replying to the address it last heard from. TCP and serial connections are reopened every
``reconnect_period_s`` while lost, and announce themselves with a heartbeat at once.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil

from bridge.mavlink.config import MavlinkConfig
from bridge.mavlink.engagement import DISENGAGED, Engagement
from bridge.mavlink.link import CommandPath, LinkError, LinkStatus
from bridge.mavlink.signing import load_signing_key
from bridge.mavlink.sticks import NEUTRAL, velocity_to_sticks
from bridge.mavlink.telemetry import MODE_NUMBERS, TelemetryState
from bridge.mavlink.tlog import TlogWriter
from fishaware.frames import Frame
from fishaware.types import VehicleState, VelocityCommand

mav = mavutil.mavlink
log = logging.getLogger("fishaware.mavlink")

MASK_VELOCITY_YAW_RATE = 0x05C7
"""type_mask: use vx, vy, vz and yaw_rate; ignore position, acceleration and yaw."""
FRAME_LOCAL_NED = 1
TELEMETRY_IDS = {
    "SYS_STATUS": 1,
    "ATTITUDE": 30,
    "LOCAL_POSITION_NED": 32,
    "GLOBAL_POSITION_INT": 33,
    "VFR_HUD": 74,
}
_DUE_SLACK = 0.05
"""A periodic duty is due this fraction of its period early (a thread's wake-up jitter)."""
_MAX_STALLS = 1000
"""Driven waits: driver calls in a row that may leave the link's clock where it was."""
_MAX_PUMP_MESSAGES = 10_000
_RESULTS = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}


def _next_due(due_s: float, period_s: float, now_s: float) -> float:
    """When a periodic duty that ran at ``now_s`` is next due: one period on, no catch-up burst."""
    nxt = due_s + period_s
    return nxt if nxt > now_s else now_s + period_s


def reopens_on_loss(url: str) -> bool:
    """Whether a lost link on ``url`` is reopened (TCP, serial) or kept open (UDP, logs)."""
    scheme = url.split(":", 1)[0].lower()
    return not (scheme.startswith("udp") or url.lower().endswith(".tlog"))


def open_connection(url: str, cfg: MavlinkConfig, key: bytes | None) -> Any:
    """A pymavlink connection for ``url`` with our GCS identity (and signing, if a key)."""
    kwargs: dict[str, Any] = {"source_system": cfg.gcs_sysid, "source_component": cfg.gcs_compid}
    if url.startswith("tcp:"):
        kwargs["retries"] = 0
    conn = mavutil.mavlink_connection(url, **kwargs)
    if isinstance(conn, mavutil.mavtcp):
        # pymavlink prints and keeps reading a closed TCP stream (a busy loop until we reopen);
        # mark it dead instead: the receiver then idles and the link reopens it.
        def dead() -> None:
            conn.dead = True

        conn.handle_eof = conn.handle_disconnect = dead
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
    return conn


class ArduSubLink:
    """A ``VehicleLink`` to ArduSub over pymavlink.

    Args:
        url: pymavlink URL (``udpin:``, ``udpout:``, ``tcp:``, serial device, or a ``.tlog``).
        config: identity, timings, command path and stick mapping.
        tlog_path: record every packet in and out here (appends across reconnections).
        clock: monotonic clock for stamps, s (the runtime's clock; replay uses the log's).
            Driven mode: the simulation's clock, which ``driver`` advances.
        on_state: called on the receiver thread (driven: inside ``pump``) with each new
            ``VehicleState``.
        on_link: called with True/False when the link comes back / is lost.
        driver: None for the threaded link. Otherwise the link starts no threads, reads no
            wall clock, and each wait calls ``driver()`` (which steps the world and so
            advances ``clock``) then ``pump()`` until done or timed out on ``clock``.
        connection: an already-open pymavlink ``mavfile`` (e.g. one end of
            ``memory.memory_pair()``) used instead of opening ``url``, which then only names
            it; never reopened; closed by ``close()``. Its source system must be our
            ``gcs_sysid``. Signing set up on it already is kept (``signing_key_file`` is
            applied only to a connection without).

    Raises:
        ValueError: for a driver or connection on a ``.tlog`` replay, or a connection that
            sends as another system than ``config.gcs_sysid``.
    """

    def __init__(
        self,
        url: str,
        config: MavlinkConfig | None = None,
        tlog_path: str | Path | None = None,
        clock: Callable[[], float] = time.monotonic,
        on_state: Callable[[VehicleState], None] | None = None,
        on_link: Callable[[bool], None] | None = None,
        driver: Callable[[], None] | None = None,
        connection: Any = None,
    ) -> None:
        self.url = url
        self.cfg = config or MavlinkConfig()
        self.replay = url.lower().endswith(".tlog")
        if self.replay and (driver is not None or connection is not None):
            raise ValueError(
                f"{url}: a .tlog replay is read on the log's own clock; expected no driver "
                "and no connection, found one"
            )
        if connection is not None and connection.mav.srcSystem != self.cfg.gcs_sysid:
            raise ValueError(
                f"{url}: connection: expected source system {self.cfg.gcs_sysid} (gcs_sysid), "
                f"found {connection.mav.srcSystem}"
            )
        self._driver = driver
        self._given_conn = connection
        self._clock = clock
        #: the clock waits measure their timeouts on: the link's own when driven, else wall
        self._wait_clock = clock if driver is not None else time.monotonic
        self._replay_now = -math.inf
        self._on_state = on_state
        self._on_link = on_link
        self._key = (
            load_signing_key(self.cfg.signing_key_file) if self.cfg.signing_key_file else None
        )
        self._tlog = TlogWriter(tlog_path) if tlog_path and not self.replay else None
        self.telemetry = TelemetryState(position_timeout_s=self.cfg.position_timeout_s)
        self._conn: Any = None
        self._cv = threading.Condition()
        self._send_lock = threading.Lock()
        self._link_lock = threading.RLock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._acks: dict[int, tuple[int, float]] = {}
        self.params: dict[str, tuple[float, float]] = {}
        self.autopilot_version: Any = None
        self.texts: deque[tuple[float, str]] = deque(maxlen=100)
        self._last_heard = -math.inf
        self._up = False
        self._ever_up = False
        self._last_reopen = -math.inf
        self._next_hb = -math.inf
        self._next_keepalive = -math.inf
        self._engagement = Engagement()
        self._sticks = NEUTRAL
        self._sticks_s = -math.inf
        self._t0 = clock()
        self.replay_done = threading.Event()
        self._n = {
            "losses": 0,
            "reconnects": 0,
            "reopens": 0,
            "rejected": 0,
            "bad": 0,
            "withheld": 0,
            "not_engaged": 0,
        }

    # ---------------------------------------------------------------------------- lifecycle
    def now(self) -> float:
        """The link's clock, s (the recording's time when replaying)."""
        return self._replay_now if self.replay else self._clock()

    @property
    def last_heard_s(self) -> float:
        """When the autopilot was last heard, on the link's clock, s (-inf: never)."""
        return self._last_heard

    @property
    def driven(self) -> bool:
        """The caller drives the link (``pump``); no threads run."""
        return self._driver is not None

    @property
    def engaged_mode(self) -> str | None:
        """The mode the last ``engage()`` chose (kept after a release; None before any)."""
        return self._engagement.mode

    @property
    def release_reason(self) -> str | None:
        """Why the link sends no commands or keepalive (None while engaging or engaged).

        ``"not engaged"`` before the first engage, ``"disengaged"`` after ``disengage()``,
        otherwise what telemetry showed (``"vehicle in MANUAL (engaged GUIDED)"``, ``"vehicle
        disarmed (engaged ALT_HOLD)"``) or why the engage failed.
        """
        return self._engagement.release_reason

    @property
    def released(self) -> bool:
        """The link is released (see ``release_reason``)."""
        return not self._engagement.active

    def connect(self, timeout_s: float | None = None) -> None:
        """Open the URL and wait for the autopilot's first heartbeat.

        Raises:
            LinkError: naming the URL when it cannot be opened or nothing answers in time.
        """
        timeout = self.cfg.connect_timeout_s if timeout_s is None else timeout_s
        deadline = self._wait_clock() + timeout
        if self.replay and not Path(self.url).is_file():
            raise LinkError(f"{self.url}: expected a readable .tlog file, found none")
        while self._conn is None:
            try:
                self._conn = self._open()
            except OSError as exc:
                if self.driven or time.monotonic() >= deadline:
                    raise LinkError(f"{self.url}: could not open the link ({exc})") from None
                time.sleep(0.2)
        if not self.driven:
            self._start_thread(self._rx_loop, "mavlink-rx")
            if not self.replay:
                self._start_thread(self._tx_loop, "mavlink-tx")
        ok = self._wait_until(
            lambda: self.telemetry.heartbeat_s > -math.inf or self.replay_done.is_set(),
            deadline - self._wait_clock(),
        )
        if not ok or self.telemetry.heartbeat_s == -math.inf:
            others = self._n["rejected"]
            self.close()
            hint = f" ({others} messages came from other system ids)" if others else ""
            raise LinkError(
                f"{self.url}: expected a HEARTBEAT from system {self.cfg.target_sysid} within "
                f"{timeout:g} s, found none{hint}"
            )
        self._up = self._ever_up = True
        if not self.replay:
            self.request_intervals()

    def _open(self) -> Any:
        """The connection: the one given to the constructor, or a new one for the URL."""
        conn = self._given_conn
        if conn is None:
            return open_connection(self.url, self.cfg, self._key)
        if self._key is not None and conn.mav.signing.secret_key is None:
            # (a caller that set signing up itself keeps its initial timestamp and link id:
            # pymavlink's defaults come from the wall clock and a process-wide counter)
            conn.setup_signing(self._key, sign_outgoing=True, allow_unsigned_callback=None)
        return conn

    def _wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until ``pred()`` holds or ``timeout_s`` has passed; whether it holds.

        Threaded: blocks on the receiver's condition (wall-clock timeout). Driven: loops
        ``driver(); pump()``, the timeout measured on the link's clock.

        Raises:
            LinkError: driven, when the driver leaves the link's clock standing.
        """
        if self._driver is None:
            with self._cv:
                return self._cv.wait_for(pred, timeout=max(0.0, timeout_s))
        deadline = self._clock() + timeout_s
        stalls = 0
        while not pred():
            before = self._clock()
            if before >= deadline:
                return False
            self._driver()
            self.pump()
            stalls = stalls + 1 if self._clock() <= before else 0
            if stalls >= _MAX_STALLS:
                raise LinkError(
                    f"{self.url}: expected the driver to advance the link's clock, found it "
                    f"at {before:g} s after {stalls} calls"
                )
        return True

    def pump(self) -> int:
        """Driven mode: take in every message available now, then the due transmit duties.

        Reads without blocking and handles each message as the receiver thread does; then
        runs the link up/down transition, the GCS heartbeat every ``heartbeat_period_s`` and
        the keepalive at ``keepalive_hz`` (while engaged), each by its next-due time on the
        link's clock. Call it after each simulation step. Returns the messages read.

        Raises:
            RuntimeError: on a threaded link (its own threads read and send).
        """
        if self._driver is None:
            raise RuntimeError(
                f"{self.url}: pump() drives a link made with a driver; this one runs threads"
            )
        if self._stop.is_set():
            return 0
        n = 0
        conn = self._conn
        while conn is not None and not getattr(conn, "dead", False) and n < _MAX_PUMP_MESSAGES:
            try:
                msg = conn.recv_msg()
            except Exception:
                self._n["bad"] += 1
                break
            if msg is None:
                break
            n += 1
            self._on_message(msg, self.now())
        self._tx_duties(self._clock())
        return n

    def _start_thread(self, target: Callable[[], None], name: str) -> None:
        t = threading.Thread(target=target, name=name, daemon=True)
        t.start()
        self._threads.append(t)

    def close(self) -> None:
        """Stop the threads, close the connection and the .tlog."""
        self._stop.set()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._threads.clear()
        with self._send_lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None
        if self._tlog is not None:
            self._tlog.close()

    def __enter__(self) -> ArduSubLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------ receive
    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            conn = self._conn
            if conn is None or getattr(conn, "dead", False):
                time.sleep(0.02)
                continue
            try:
                msg = (
                    conn.recv_msg() if self.replay else conn.recv_match(blocking=True, timeout=0.05)
                )
            except Exception:
                if conn is self._conn:  # not the old socket a reopen just closed
                    self._n["bad"] += 1
                time.sleep(0.005)
                continue
            if msg is None:
                if self.replay:
                    self.replay_done.set()
                    with self._cv:
                        self._cv.notify_all()
                    return
                continue
            if self.replay:
                self._replay_now = float(msg._timestamp)
            self._on_message(msg, self.now())

    def _on_message(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self._n["bad"] += 1
            return
        self._record(msg.get_msgbuf())
        if msg.get_srcSystem() != self.cfg.target_sysid:
            self._n["rejected"] += 1
            return
        self._last_heard = now
        if not self._up and self._ever_up:
            self._update_link(now)
        if kind == "HEARTBEAT" and msg.get_srcComponent() != self.cfg.target_compid:
            return  # a camera or companion of the vehicle: heard, but not its mode or arming
        with self._cv:
            changed = self.telemetry.update(msg, now)
            if kind == "HEARTBEAT":
                why = self._engagement.observe(self.telemetry.mode, self.telemetry.armed)
                if why is not None:
                    log.warning("%s: released, sending nothing but heartbeats: %s", self.url, why)
            elif kind == "COMMAND_ACK":
                self._acks[msg.command] = (msg.result, now)
            elif kind == "PARAM_VALUE":
                name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
                self.params[name] = (float(msg.param_value), now)
            elif kind == "AUTOPILOT_VERSION":
                self.autopilot_version = msg
            elif kind == "STATUSTEXT":
                self.texts.append((now, str(msg.text)))
            self._cv.notify_all()
        if changed and self._on_state is not None:
            state = self.telemetry.state(now)
            if state is not None:
                self._on_state(state)

    # --------------------------------------------------------------------------------- send
    def _heard_recently(self, now: float) -> bool:
        return now - self._last_heard <= self.cfg.link_timeout_s

    def _send(self, msg: Any) -> bool:
        with self._send_lock:
            conn = self._conn
            if conn is None or self.replay:
                return False
            try:
                conn.mav.send(msg)
            except OSError:
                return False
            self._record(msg.get_msgbuf())
        return True

    def _record(self, packet: bytes) -> None:
        """Append a packet to the .tlog: wall-clock stamped, or on the link's clock if driven."""
        if self._tlog is not None:
            stamp = max(0.0, self._clock()) if self.driven else None
            self._tlog.write(packet, stamp)

    def _tx_loop(self) -> None:
        period = 1.0 / self.cfg.keepalive_hz
        while not self._stop.is_set():
            self._tx_duties(self._clock())
            self._stop.wait(period)

    def _tx_duties(self, now: float) -> None:
        """Link transition, then the GCS heartbeat and the keepalive when due (link clock)."""
        self._check_link(now)
        hb_period = self.cfg.heartbeat_period_s
        if now + _DUE_SLACK * hb_period >= self._next_hb:
            self._next_hb = _next_due(self._next_hb, hb_period, now)
            self._send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # GCS, ACTIVE
        ka_period = 1.0 / self.cfg.keepalive_hz
        if (
            self._engagement.active
            and self._heard_recently(now)
            and now + _DUE_SLACK * ka_period >= self._next_keepalive
        ):
            self._next_keepalive = _next_due(self._next_keepalive, ka_period, now)
            fresh = now - self._sticks_s <= self.cfg.command_hold_s
            self._send_sticks(self._sticks if fresh else NEUTRAL)

    def send_neutral_sticks(self) -> bool:
        """Send one neutral MANUAL_CONTROL now, on explicit request, engaged or not.

        For a preflight: a vehicle without an RC receiver reports its pilot-input failsafe
        until sticks arrive; neutral sticks tell that apart from a real failsafe. Returns
        False (nothing sent) on a replay or a closed connection.
        """
        return self._send_sticks(NEUTRAL)

    def _send_sticks(self, sticks: tuple[int, int, int, int]) -> bool:
        x, y, z, r = sticks
        return self._send(mav.MAVLink_manual_control_message(self.cfg.target_sysid, x, y, z, r, 0))

    def _update_link(self, now: float) -> bool:
        """Run the up/down transition for ``now``; the one place link state changes.

        Returns:
            Whether the link is up after the transition.
        """
        with self._link_lock:
            heard = self._heard_recently(now)
            if self._up and not heard:
                self._up = False
                self._n["losses"] += 1
                log.warning(
                    "%s: link lost: autopilot unheard for %.2f s", self.url, now - self._last_heard
                )
                if self._on_link is not None:
                    self._on_link(False)
            elif not self._up and heard and self._ever_up:
                self._up = True
                self._n["reconnects"] += 1
                log.warning("%s: link back after %d loss(es)", self.url, self._n["losses"])
                self.request_intervals()
                if self._on_link is not None:
                    self._on_link(True)
            return self._up

    def _check_link(self, now: float) -> None:
        up = self._update_link(now)
        if (
            not up
            and self._ever_up
            and self._given_conn is None
            and reopens_on_loss(self.url)
            and now - self._last_reopen >= self.cfg.reconnect_period_s
        ):
            self._last_reopen = now
            if self._reopen():
                self._next_hb = -math.inf  # announce the new connection at once

    def _reopen(self) -> bool:
        with self._send_lock:
            old, self._conn = self._conn, None
            if old is not None:
                old.close()
            try:
                self._conn = open_connection(self.url, self.cfg, self._key)
            except OSError as exc:
                log.info("%s: reopen failed (%s); retrying", self.url, exc)
                return False
            self._n["reopens"] += 1
            return True

    def request_intervals(self, rate_hz: float | None = None) -> None:
        """Ask for every telemetry message at ``rate_hz`` (default: config telemetry_hz)."""
        us = 1e6 / (rate_hz or self.cfg.telemetry_hz)
        for msg_id in TELEMETRY_IDS.values():
            self._send(self._command_msg(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, us]))

    def _command_msg(self, command: int, params: list[float], confirmation: int = 0) -> Any:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        return mav.MAVLink_command_long_message(
            self.cfg.target_sysid, self.cfg.target_compid, command, confirmation, *p
        )

    def command(self, command: int, params: list[float], timeout_s: float | None = None) -> int:
        """Send COMMAND_LONG and return the COMMAND_ACK result (retried once at half time).

        Raises:
            LinkError: when the link is down or no ACK comes within the timeout.
        """
        timeout = self.cfg.ack_timeout_s if timeout_s is None else timeout_s
        name = mav.enums["MAV_CMD"][command].name if command in mav.enums["MAV_CMD"] else command
        if self.replay:
            raise LinkError(f"{self.url}: a recorded log is read-only; cannot send {name}")
        if not self._heard_recently(self._clock()):
            raise LinkError(f"{self.url}: autopilot not heard recently; not sending {name}")
        with self._cv:
            self._acks.pop(command, None)
        start = self._wait_clock()
        for attempt in range(2):
            self._send(self._command_msg(command, params, attempt))
            if self._wait_until(lambda: command in self._acks, timeout / 2):
                return self._acks[command][0]
        raise LinkError(
            f"{self.url}: expected COMMAND_ACK for {name} within "
            f"{self._wait_clock() - start:.1f} s, found none"
        )

    def _wait_heartbeat(
        self, pred: Callable[[], bool], after_s: float, what: str, t: float
    ) -> None:
        if not self._wait_until(lambda: self.telemetry.heartbeat_s > after_s and pred(), t):
            raise LinkError(
                f"{self.url}: expected a heartbeat showing {what} within {t:g} s, found "
                f"mode {self.telemetry.mode}, armed={self.telemetry.armed}"
            )

    def _ack_ok(self, result: int, what: str, hint: str = "") -> None:
        if result != mav.MAV_RESULT_ACCEPTED:
            raise LinkError(
                f"{self.url}: expected {what} to be ACCEPTED, found {_RESULTS.get(result, result)}"
                + hint
            )

    def arm(self, timeout_s: float | None = None) -> None:
        """Arm; confirmed by COMMAND_ACK ACCEPTED and a heartbeat with the armed flag."""
        t0 = self.now()
        self._ack_ok(self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]), "ARM")
        self._wait_heartbeat(
            lambda: self.telemetry.armed, t0, "armed", timeout_s or self.cfg.confirm_timeout_s
        )

    def disarm(self, timeout_s: float | None = None, force: bool = False) -> None:
        """Disarm; confirmed by COMMAND_ACK and a heartbeat without the armed flag."""
        t0 = self.now()
        params = [0.0, 21196.0 if force else 0.0]
        self._ack_ok(self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, params), "DISARM")
        self._wait_heartbeat(
            lambda: not self.telemetry.armed,
            t0,
            "disarmed",
            timeout_s or self.cfg.confirm_timeout_s,
        )

    def set_mode(self, mode: str, timeout_s: float | None = None) -> None:
        """Switch to an ArduSub mode by name; confirmed by COMMAND_ACK and heartbeat."""
        if mode not in MODE_NUMBERS:
            raise ValueError(f"mode: expected one of {', '.join(MODE_NUMBERS)}, found {mode!r}")
        number = MODE_NUMBERS[mode]
        t0 = self.now()
        result = self.command(mav.MAV_CMD_DO_SET_MODE, [1.0, float(number)])
        hint = (
            " (GUIDED and POSHOLD need a position estimate)"
            if mode in ("GUIDED", "POSHOLD")
            else ""
        )
        self._ack_ok(result, f"mode {mode}", hint)
        self._wait_heartbeat(
            lambda: self.telemetry.heartbeat.custom_mode == number,
            t0,
            f"mode {mode}",
            timeout_s or self.cfg.confirm_timeout_s,
        )

    def engage(self, timeout_s: float | None = None) -> CommandPath:
        """Pick the command path, switch to its mode, zero the command and arm.

        GUIDED when the config allows and a position estimate exists (falling back to ALT_HOLD
        if the autopilot refuses GUIDED); otherwise ALT_HOLD + MANUAL_CONTROL. The keepalive
        runs from the start (neutral sticks before arming, for a pilot-input failsafe that
        waits for sticks); the mode chosen becomes ``engaged_mode``, and commands go out only
        while the vehicle is armed in it. A failed engage leaves the link released.
        """
        with self._cv:
            self._engagement.begin()
            self._next_keepalive = -math.inf
            has_position = self.telemetry.position_valid(self.now())
        try:
            want_guided = self.cfg.path == "guided" or (self.cfg.path == "auto" and has_position)
            mode = "GUIDED" if want_guided else "ALT_HOLD"
            try:
                self.set_mode(mode, timeout_s)
            except LinkError as exc:
                if not want_guided or self.cfg.path == "guided":
                    raise
                log.warning("%s; falling back to ALT_HOLD + MANUAL_CONTROL", exc)
                mode = "ALT_HOLD"
                self.set_mode(mode, timeout_s)
            with self._cv:
                self._engagement.chose(mode)
            self.stop()
            if not self.telemetry.armed:
                self.arm(timeout_s)
        except BaseException as exc:
            with self._cv:
                self._engagement.release(f"engage failed: {exc}")
            raise
        with self._cv:
            why = self._engagement.finish(self.telemetry.mode, self.telemetry.armed)
        if why is not None:
            log.warning("%s: released right after engaging: %s", self.url, why)
        return self.command_path()

    def disengage(
        self, disarm: bool = True, timeout_s: float | None = None, force: bool = False
    ) -> bool:
        """Hand the vehicle back: one zero command, release, then disarm unless told not to.

        The zero command (velocity setpoint in GUIDED, neutral sticks in ALT_HOLD) goes out
        only if the link is still engaged in the vehicle's mode; after it the link sends
        nothing but heartbeats until the next ``engage()``. Returns whether the zero command
        was sent.

        Raises:
            LinkError: when the disarm is refused or not confirmed (the link stays released).
        """
        now = self._clock()
        with self._cv:
            path = self.command_path()
            self._engagement.release(DISENGAGED)
        sent = False
        if path != CommandPath.NONE and not self.replay and self._heard_recently(now):
            self._sticks, self._sticks_s = NEUTRAL, now
            sent = self._send_command(path, VelocityCommand.stop(self.now(), "disengage"), now)
        if disarm and self.telemetry.armed:
            self.disarm(timeout_s, force)
        return sent

    def command_path(self) -> CommandPath:
        """The path ``send_velocity`` uses now: the engaged mode's, or NONE when released."""
        mode = self.telemetry.mode
        if not self._engagement.commands(mode):
            return CommandPath.NONE
        return CommandPath.GUIDED if mode == "GUIDED" else CommandPath.MANUAL_CONTROL

    def send_velocity(self, cmd: VelocityCommand) -> bool:
        """Command a velocity (world NED or body FRD) and yaw rate on the engaged path.

        Returns False, sending nothing, when the autopilot was not heard recently, the link
        is a replay, or the link is not engaged in the vehicle's current mode (released by
        a pilot's mode change, a disarm, ``disengage()``, or never engaged).
        """
        now = self._clock()
        if self.replay or not self._heard_recently(now):
            self._n["withheld"] += 1
            return False
        path = self.command_path()
        if path == CommandPath.NONE:
            self._n["not_engaged"] += 1
            return False
        return self._send_command(path, cmd, now)

    def _send_command(self, path: CommandPath, cmd: VelocityCommand, now: float) -> bool:
        if path == CommandPath.GUIDED:
            frame = FRAME_LOCAL_NED if cmd.frame == Frame.WORLD_NED else self.cfg.body_frame
            vx, vy, vz = (float(c) for c in cmd.velocity_m_s)
            boot_ms = int((now - self._t0) * 1000) & 0xFFFFFFFF
            return self._send(
                mav.MAVLink_set_position_target_local_ned_message(
                    boot_ms,
                    self.cfg.target_sysid,
                    self.cfg.target_compid,
                    frame,
                    MASK_VELOCITY_YAW_RATE,
                    0.0,
                    0.0,
                    0.0,
                    vx,
                    vy,
                    vz,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    float(cmd.yaw_rate_rad_s),
                )
            )
        body = cmd.in_body(self.telemetry.rpy_rad[2]).velocity_m_s
        sticks = velocity_to_sticks(body, cmd.yaw_rate_rad_s, self.cfg.sticks)
        self._sticks, self._sticks_s = sticks, now
        return self._send_sticks(sticks)

    def stop(self) -> bool:
        """Zero velocity and yaw rate on the engaged path (False, nothing sent, if released)."""
        self._sticks, self._sticks_s = NEUTRAL, self._clock()
        return self.send_velocity(VelocityCommand.stop(self.now(), "stop"))

    # ---------------------------------------------------------------------------- queries
    def latest_state(self, max_age_s: float) -> VehicleState | None:
        """Newest state, or None when attitude or depth is older than ``max_age_s``."""
        now = self.now()
        with self._cv:
            st = self.telemetry.state(now)
        if (
            st is None
            or now - st.attitude_stamp_s > max_age_s
            or now - st.depth_stamp_s > max_age_s
        ):
            return None
        return st

    def get_param(self, name: str, timeout_s: float = 1.5) -> float | None:
        """Read one parameter (PARAM_REQUEST_READ); None if the autopilot has no such name."""
        if self.replay or not self._heard_recently(self._clock()):
            raise LinkError(f"{self.url}: autopilot not heard recently; cannot read {name}")
        t0 = self.now()
        for _ in range(2):
            self._send(
                mav.MAVLink_param_request_read_message(
                    self.cfg.target_sysid, self.cfg.target_compid, name.encode(), -1
                )
            )
            if self._wait_until(
                lambda: name in self.params and self.params[name][1] >= t0, timeout_s / 2
            ):
                return self.params[name][0]
        return None

    def set_param(self, name: str, value: float, timeout_s: float = 1.5) -> None:
        """Write one parameter and wait for the autopilot to echo the new value."""
        t0 = self.now()
        msg = mav.MAVLink_param_set_message(
            self.cfg.target_sysid, self.cfg.target_compid, name.encode(), float(value), 9
        )
        self._send(msg)
        ok = self._wait_until(
            lambda: (
                name in self.params
                and self.params[name][1] >= t0
                and abs(self.params[name][0] - value) < 1e-3
            ),
            timeout_s,
        )
        if not ok:
            raise LinkError(f"{self.url}: expected PARAM_VALUE {name}={value:g}, found none")

    def request_autopilot_version(self, timeout_s: float = 1.5) -> Any:
        """AUTOPILOT_VERSION via MAV_CMD_REQUEST_MESSAGE (None if not answered)."""
        try:
            self.command(mav.MAV_CMD_REQUEST_MESSAGE, [148.0], timeout_s)
        except LinkError:
            return None
        self._wait_until(lambda: self.autopilot_version is not None, timeout_s)
        return self.autopilot_version

    def status(self) -> LinkStatus:
        """Link health counters; ``up`` is the same state ``on_link`` reports."""
        now = self.now()
        up = self._update_link(now) if self._ever_up else self._heard_recently(now)
        n = self._n
        return LinkStatus(
            self.url,
            up,
            self._last_heard,
            n["losses"],
            n["reconnects"],
            n["reopens"],
            n["rejected"],
            n["bad"],
            n["withheld"],
            self.replay,
            n["not_engaged"],
            self._engagement.mode,
            self._engagement.release_reason,
        )

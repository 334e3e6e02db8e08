"""ArduSub telemetry messages -> ``VehicleState``, with a stamp per part (pure, no I/O).

Used unchanged by the live link and by ``.tlog`` replay, so both paths decode alike.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bridge.mavlink import convert
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import VehicleState

SUB_MODES: dict[int, str] = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    7: "CIRCLE",
    9: "SURFACE",
    16: "POSHOLD",
    19: "MANUAL",
    20: "MOTOR_DETECT",
    21: "SURFTRAK",
}
MODE_NUMBERS: dict[str, int] = {name: num for num, name in SUB_MODES.items()}
ARMED_FLAG = 128
NEG_INF = -math.inf


@dataclass(slots=True)
class Heartbeat:
    """The autopilot's last heartbeat."""

    mav_type: int = -1
    autopilot: int = -1
    base_mode: int = 0
    custom_mode: int = -1
    system_status: int = 0


@dataclass(frozen=True, slots=True)
class SensorStatus:
    """SYS_STATUS onboard_control_sensors_* bitmasks (MAV_SYS_STATUS_SENSOR)."""

    present: int = 0
    enabled: int = 0
    health: int = 0

    def unhealthy(self) -> int:
        """Bits present and enabled but not healthy: what the autopilot reports as failing."""
        return self.present & self.enabled & ~self.health


@dataclass(frozen=True, slots=True)
class StatusText:
    """One STATUSTEXT from the autopilot.

    Attributes:
        stamp_s: when it arrived, on the link's clock, s.
        severity: MAV_SEVERITY (0 emergency ... 2 critical, 4 warning, 6 info).
        text: the message, NUL padding removed.
    """

    stamp_s: float
    severity: int
    text: str


@dataclass(slots=True)
class TelemetryState:
    """Accumulates telemetry; ``state()`` builds the ``VehicleState`` the runtime reads."""

    position_timeout_s: float = 2.0
    heartbeat: Heartbeat = field(default_factory=Heartbeat)
    rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rate_rad_s: float = 0.0
    position_ned_m: tuple[float, float] = (0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    depth_m: float = 0.0
    depth_rate_m_s: float = 0.0
    battery_v: float = math.nan
    heartbeat_s: float = NEG_INF
    attitude_s: float = NEG_INF
    position_s: float = NEG_INF
    depth_s: float = NEG_INF
    sensors: SensorStatus = field(default_factory=SensorStatus)
    sensors_s: float = NEG_INF
    texts: deque[StatusText] = field(default_factory=lambda: deque(maxlen=200))
    counts: dict[str, int] = field(default_factory=dict)
    first_s: dict[str, float] = field(default_factory=dict)
    last_s: dict[str, float] = field(default_factory=dict)

    def update(self, msg: Any, stamp_s: float) -> bool:
        """Fold one message from the autopilot in; True when it changed the state."""
        kind = msg.get_type()
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self.first_s.setdefault(kind, stamp_s)
        self.last_s[kind] = stamp_s
        if kind == "HEARTBEAT":
            self.heartbeat = Heartbeat(
                msg.type, msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status
            )
            self.heartbeat_s = stamp_s
        elif kind == "ATTITUDE":
            if not all(math.isfinite(v) for v in (msg.roll, msg.pitch, msg.yaw, msg.yawspeed)):
                return False
            self.rpy_rad = (msg.roll, msg.pitch, msg.yaw)
            self.yaw_rate_rad_s = msg.yawspeed
            self.attitude_s = stamp_s
        elif kind == "LOCAL_POSITION_NED":
            if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)):
                return False
            self.position_ned_m = (msg.x, msg.y)
            self.velocity_ned_m_s = (msg.vx, msg.vy, msg.vz)
            self.position_s = stamp_s
        elif kind == "GLOBAL_POSITION_INT":
            self.depth_m = convert.relative_alt_mm_to_depth_m(msg.relative_alt)
            self.depth_rate_m_s = convert.cm_s_to_m_s(msg.vz)
            self.depth_s = stamp_s
        elif kind == "SYS_STATUS":
            self.battery_v = convert.mv_to_volts(msg.voltage_battery)
            self.sensors = SensorStatus(
                int(msg.onboard_control_sensors_present),
                int(msg.onboard_control_sensors_enabled),
                int(msg.onboard_control_sensors_health),
            )
            self.sensors_s = stamp_s
        elif kind == "STATUSTEXT":
            text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else msg.text
            self.texts.append(StatusText(stamp_s, int(msg.severity), str(text).rstrip("\x00")))
            return False
        else:
            return False
        return True

    @property
    def armed(self) -> bool:
        """Motors armed, from the last heartbeat."""
        return bool(self.heartbeat.base_mode & ARMED_FLAG)

    @property
    def mode(self) -> str:
        """Mode name from the last heartbeat ("UNKNOWN(n)" for numbers ArduSub lacks)."""
        n = self.heartbeat.custom_mode
        return SUB_MODES.get(n, f"UNKNOWN({n})")

    def position_valid(self, now_s: float) -> bool:
        """LOCAL_POSITION_NED arrived within ``position_timeout_s``."""
        return now_s - self.position_s <= self.position_timeout_s

    def state(self, now_s: float) -> VehicleState | None:
        """The vehicle state (None before the first heartbeat and attitude)."""
        if self.heartbeat_s == NEG_INF or self.attitude_s == NEG_INF:
            return None
        valid = self.position_valid(now_s)
        north, east = self.position_ned_m if valid else (0.0, 0.0)
        pose = Pose.from_rpy(
            *self.rpy_rad, [north, east, self.depth_m], Frame.WORLD_NED, Frame.BODY_FRD
        )
        if valid:
            vel = np.array(
                [self.velocity_ned_m_s[0], self.velocity_ned_m_s[1], self.depth_rate_m_s]
            )
        else:
            vel = np.array([0.0, 0.0, self.depth_rate_m_s])
        stamps = (self.heartbeat_s, self.attitude_s, self.position_s, self.depth_s)
        return VehicleState(
            stamp_s=max(stamps),
            pose=pose,
            velocity_m_s=vel,
            yaw_rate_rad_s=self.yaw_rate_rad_s,
            armed=self.armed,
            mode=self.mode,
            position_valid=valid,
            attitude_stamp_s=self.attitude_s,
            position_stamp_s=self.position_s,
            depth_stamp_s=self.depth_s,
            heartbeat_stamp_s=self.heartbeat_s,
        )

    def rate_hz(self, kind: str) -> float:
        """Average receive rate of one message type over the time it has been seen, Hz."""
        n = self.counts.get(kind, 0)
        if n < 2:
            return 0.0
        span = self.last_s[kind] - self.first_s[kind]
        return (n - 1) / span if span > 0 else 0.0

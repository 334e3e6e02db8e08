"""Telemetry the simulated ArduSub streams, and the per-message intervals a GCS sets."""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any

from pymavlink import mavutil

from bridge.mavlink import convert
from sim_tests.autopilot.modes import SubMode

if TYPE_CHECKING:
    from sim_tests.autopilot.endpoint import SimAutopilot

mav = mavutil.mavlink

HEARTBEAT, SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED = 0, 1, 30, 32
GLOBAL_POSITION_INT, VFR_HUD, AUTOPILOT_VERSION = 33, 74, 148
STREAMED = (SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD)

# REQUEST_DATA_STREAM groups as ArduPilot's SRx_ parameters map them.
_STREAM_GROUPS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS,),
    mav.MAV_DATA_STREAM_POSITION: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),
    mav.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (VFR_HUD,),
}
_S = mav  # MAV_SYS_STATUS_* bits
_ALWAYS = (
    _S.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | _S.MAV_SYS_STATUS_SENSOR_3D_MAG
    | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | _S.MAV_SYS_STATUS_PREARM_CHECK
    | _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
)
"""Present, enabled and healthy on a working ArduSub (GCS.cpp, GCS_Sub.cpp)."""
_DEPTH = _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
_AHRS = _S.MAV_SYS_STATUS_AHRS
_BATTERY = _S.MAV_SYS_STATUS_SENSOR_BATTERY
_RC = _S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
_HOLD = _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
_GEOFENCE = _S.MAV_SYS_STATUS_GEOFENCE
_HOLD_MODES = frozenset({SubMode.ALT_HOLD, SubMode.GUIDED, SubMode.SURFACE, SubMode.POSHOLD})
"""Modes in which GCS_Sub enables (and reports healthy) depth and position control."""


def sensor_bits(ap: SimAutopilot) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, health) as ArduSub sets them for the autopilot's state.

    The depth sensor (ABSOLUTE_PRESSURE), EKF (AHRS) and battery lose their health bit under
    the matching fault; RC_RECEIVER appears once MANUAL_CONTROL was seen (overrides count as RC
    input) and stays healthy (the pilot-input failsafe is not an RC failsafe); GEOFENCE is
    neither present nor enabled (no fence) but healthy, as AC_Fence reports "not failed": a
    cleared health bit reads as a breach in MAVProxy.
    """
    fs = ap.failsafe
    present = _ALWAYS | _DEPTH | _AHRS | _BATTERY | _HOLD
    enabled = _ALWAYS | _DEPTH | _AHRS | _BATTERY
    health = _ALWAYS | _GEOFENCE
    if ap.mode in _HOLD_MODES:
        enabled |= _HOLD
        health |= _HOLD
    if ap.sticks_ever:
        present |= _RC
        enabled |= _RC
        health |= _RC
    if not fs.depth_sensor:
        health |= _DEPTH
    if not fs.ekf:
        health |= _AHRS
    if not fs.battery:
        health |= _BATTERY
    return present, enabled, health


class TelemetryScheduler:
    """Which message is due when; heartbeat fixed at 1 Hz unless a GCS changes it."""

    def __init__(self, default_hz: float) -> None:
        self.default_hz = default_hz
        self.interval_s: dict[int, float | None] = {HEARTBEAT: 1.0}
        for m in STREAMED:
            self.interval_s[m] = 1.0 / default_hz if default_hz > 0 else None
        self.next_due_s: dict[int, float] = {}
        self.texts: deque[tuple[int, str]] = deque(maxlen=20)

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 default, >0 us. False if not streamable."""
        if msg_id not in self.interval_s:
            return False
        if interval_us == -1:
            self.interval_s[msg_id] = None
        elif interval_us == 0:
            self.interval_s[msg_id] = (
                1.0 if msg_id == HEARTBEAT else (1.0 / self.default_hz if self.default_hz else None)
            )
        elif interval_us > 0:
            self.interval_s[msg_id] = max(interval_us * 1e-6, 0.001)
        else:
            return False
        self.next_due_s.pop(msg_id, None)
        return True

    def set_stream(self, stream_id: int, rate_hz: float) -> None:
        """Legacy REQUEST_DATA_STREAM: a rate for a group of messages (0 stops it)."""
        ids = STREAMED if stream_id == mav.MAV_DATA_STREAM_ALL else _STREAM_GROUPS.get(stream_id)
        for m in ids or ():
            self.interval_s[m] = 1.0 / rate_hz if rate_hz > 0 else None
            self.next_due_s.pop(m, None)

    def queue_text(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        """A STATUSTEXT (MAV_SEVERITY ``severity``) to send with the next telemetry."""
        self.texts.append((severity, text))

    def send_due(self, ap: SimAutopilot, now_s: float) -> None:
        """Send every message whose interval has elapsed, then queued STATUSTEXTs."""
        for msg_id, interval in self.interval_s.items():
            if interval is None:
                continue
            due = self.next_due_s.get(msg_id, now_s)
            if now_s + 1e-9 < due:
                continue
            # Catch up without bursting after a pause: next slot from now if we fell behind.
            self.next_due_s[msg_id] = due + interval if due + interval > now_s else now_s + interval
            msg = self.build(ap, msg_id, now_s)
            if msg is not None:
                ap._send(msg)
        while self.texts:
            severity, text = self.texts.popleft()
            ap._send(mav.MAVLink_statustext_message(severity, text.encode()[:50]))

    def build(self, ap: SimAutopilot, msg_id: int, now_s: float) -> Any:
        """The message ``msg_id`` describing the autopilot now, or None if it has none."""
        v = ap.vehicle
        boot_ms = int(max(0.0, now_s - ap.boot_s) * 1000.0) & 0xFFFFFFFF
        depth = float(v.position_m[2])
        vel = v.world_velocity_m_s
        if msg_id == HEARTBEAT:
            base = 81 | (mav.MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
            if ap.failsafe.critical:  # GCS_MAVLINK_Sub::vehicle_system_status
                status = mav.MAV_STATE_CRITICAL
            else:
                status = mav.MAV_STATE_ACTIVE if ap.armed else mav.MAV_STATE_STANDBY
            return mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_SUBMARINE,
                mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base,
                int(ap.mode),
                status,
                3,
            )
        if msg_id == SYS_STATUS:
            present, enabled, health = sensor_bits(ap)
            return mav.MAVLink_sys_status_message(
                present,
                enabled,
                health,
                250,
                convert.volts_to_mv(ap.battery_v()),
                150,
                90,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        if msg_id == ATTITUDE:
            return mav.MAVLink_attitude_message(
                boot_ms, 0.0, 0.0, v.yaw_rad, 0.0, 0.0, v.yaw_rate_rad_s
            )
        if msg_id == LOCAL_POSITION_NED:
            if not ap.position_estimate:
                return None  # the EKF has no position: ArduSub does not stream it
            p = v.position_m
            return mav.MAVLink_local_position_ned_message(
                boot_ms, p[0], p[1], p[2], vel[0], vel[1], vel[2]
            )
        if msg_id == GLOBAL_POSITION_INT:
            north, east = (v.position_m[0], v.position_m[1]) if ap.position_estimate else (0, 0)
            lat, lon = convert.ned_to_latlon(
                ap.cfg.origin_lat_deg, ap.cfg.origin_lon_deg, north, east
            )
            vx, vy = (vel[0], vel[1]) if ap.position_estimate else (0.0, 0.0)
            return mav.MAVLink_global_position_int_message(
                boot_ms,
                convert.deg_to_dege7(lat),
                convert.deg_to_dege7(lon),
                convert.m_to_mm(-depth),
                convert.depth_m_to_relative_alt_mm(depth),
                convert.m_s_to_cm_s(vx),
                convert.m_s_to_cm_s(vy),
                convert.m_s_to_cm_s(vel[2]),
                convert.heading_rad_to_cdeg(v.yaw_rad),
            )
        if msg_id == VFR_HUD:
            ground = math.hypot(vel[0], vel[1]) if ap.position_estimate else 0.0
            body, _ = ap._last_cmd
            throttle = min(100, int(100 * float(max(abs(body[0]), abs(body[1]), abs(body[2])))))
            return mav.MAVLink_vfr_hud_message(
                ground, ground, convert.heading_rad_to_deg_int(v.yaw_rad), throttle, -depth, -vel[2]
            )
        if msg_id == AUTOPILOT_VERSION:
            major, minor, patch = ap.cfg.firmware_version
            return mav.MAVLink_autopilot_version_message(
                mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
                convert.encode_flight_sw_version(major, minor, patch),
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                ap.cfg.sysid,
            )
        return None

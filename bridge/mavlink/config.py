"""Settings of the bridge's MAVLink link (section ``mavlink`` of the config file)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fishaware.config import spec


@dataclass(frozen=True, slots=True)
class StickMapping:
    """How a velocity command becomes MANUAL_CONTROL sticks on the ALT_HOLD path.

    Each axis is linear: ``stick = 1000 * v / full_m_s`` clipped to +-1000 (x forward,
    y right, r yaw). Heave uses z (0..1000, 500 neutral) and jumps over ArduSub's throttle
    deadzone: ``z = 500 -+ (deadzone + (500 - deadzone) * |v_down| / full)``, up being z > 500.
    Set the full-stick values to what the vehicle achieves at full stick (on the simulator:
    its speed limits; on a real BlueROV2 measure them, e.g. with ``preflight --motion-test``).
    """

    surge_full_m_s: float = spec(1.0, 0.05, 5.0, "forward speed at full x stick, m/s")
    sway_full_m_s: float = spec(0.6, 0.05, 5.0, "lateral speed at full y stick, m/s")
    heave_full_m_s: float = spec(
        0.5, 0.05, 5.0, "climb/descent at full z stick (PILOT_SPEED_*), m/s"
    )
    yaw_full_deg_s: float = spec(60.0, 1.0, 360.0, "yaw rate at full r stick, deg/s")
    throttle_deadzone: int = spec(100, 0, 400, "ArduSub THR_DZ, in z units either side of 500")


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    """The GCS identity, timings and command paths of the link to ArduSub."""

    gcs_sysid: int = spec(255, 1, 255, "our system id; ArduSub takes control only from 255")
    gcs_compid: int = spec(190, 0, 255, "our component id (190 = MAV_COMP_ID_MISSIONPLANNER)")
    target_sysid: int = spec(1, 1, 255, "the autopilot's system id; other systems are ignored")
    target_compid: int = spec(1, 0, 255, "the autopilot's component id")
    heartbeat_period_s: float = spec(1.0, 0.2, 5.0, "GCS HEARTBEAT period, s")
    keepalive_hz: float = spec(10.0, 1.0, 50.0, "MANUAL_CONTROL rate (pilot-input failsafe), Hz")
    telemetry_hz: float = spec(10.0, 1.0, 50.0, "rate requested for each telemetry message, Hz")
    link_timeout_s: float = spec(0.8, 0.2, 10.0, "autopilot unheard this long -> link lost, s")
    reconnect_period_s: float = spec(
        2.0, 0.5, 60.0, "TCP/serial: reopen this often while lost (UDP is never reopened), s"
    )
    connect_timeout_s: float = spec(10.0, 0.1, 120.0, "wait this long for the first heartbeat, s")
    ack_timeout_s: float = spec(1.5, 0.1, 30.0, "wait this long for a COMMAND_ACK, s")
    confirm_timeout_s: float = spec(3.0, 0.5, 30.0, "wait this long for a heartbeat to confirm, s")
    position_timeout_s: float = spec(2.0, 0.1, 30.0, "LOCAL_POSITION_NED older than this: none, s")
    command_hold_s: float = spec(
        0.5, 0.05, 3.0, "sticks go neutral when no velocity command came for this long, s"
    )
    path: Literal["auto", "guided", "manual"] = spec(
        "auto", doc="command path: GUIDED when a position exists (auto), or force one"
    )
    body_frame: Literal[8, 12] = spec(
        8, doc="MAV_FRAME for body-frame velocity: 8 BODY_NED (heading-aligned) or 12 BODY_FRD"
    )
    signing_key_file: str = spec("", doc="MAVLink 2 signing key file; empty: no signing")
    sticks: StickMapping = spec(StickMapping(), doc="velocity -> MANUAL_CONTROL mapping")

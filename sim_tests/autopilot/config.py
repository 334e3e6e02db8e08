"""Settings of the simulated autopilot: ArduSub parameter defaults and simulation choices."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fishaware.config import spec


@dataclass(frozen=True, slots=True)
class SimAutopilotConfig:
    """Initial parameter values and behaviour of the simulated ArduSub.

    The ArduSub parameters (``fs_*``, ``pilot_speed_*``, ``wpnav_speed_cm_s``, the system ids)
    are also readable and settable over MAVLink under their ArduSub names, which depend on
    ``release`` ("4.7": MAV_SYSID, MAV_GCS_SYSID; "4.5": SYSID_THISMAV, SYSID_MYGCS).
    """

    release: Literal["4.7", "4.5"] = spec("4.7", doc="ArduSub release whose names to use")
    firmware_version: tuple[int, int, int] = spec((4, 7, 0), doc="reported firmware version")
    sysid: int = spec(1, 1, 255, "MAV_SYSID: this vehicle's system id")
    gcs_sysid: int = spec(255, 1, 255, "MAV_GCS_SYSID: the only GCS accepted for control")
    enforce_gcs_sysid: bool = spec(
        False, doc="MAV_OPTIONS bit 0 (4.5: SYSID_ENFORCE): ignore all traffic not from the GCS"
    )
    fs_gcs_enable: int = spec(
        2, 0, 4, "FS_GCS_ENABLE: 0 off, 1 warn, 2 disarm, 3 ALT_HOLD, 4 SURFACE"
    )
    fs_gcs_timeout_s: float = spec(5.0, 0.1, 120.0, "FS_GCS_TIMEOUT: GCS heartbeat timeout, s")
    fs_pilot_input: int = spec(2, 0, 2, "FS_PILOT_INPUT: 0 off, 1 warn, 2 disarm")
    fs_pilot_timeout_s: float = spec(3.0, 0.1, 3.0, "FS_PILOT_TIMEOUT: pilot input timeout, s")
    fs_leak_enable: int = spec(1, 0, 2, "FS_LEAK_ENABLE: 0 off, 1 warn only, 2 SURFACE")
    fs_ekf_action: int = spec(1, 0, 2, "FS_EKF_ACTION: 0 off, 1 warn only, 2 disarm")
    batt_fs_low_act: int = spec(
        0, 0, 3, "BATT_FS_LOW_ACT: 0 none, 1 warn, 2 disarm, 3 SURFACE (battery failsafe)"
    )
    rc_override_time_s: float = spec(
        3.0, 0.0, 120.0, "RC_OVERRIDE_TIME: how long the last MANUAL_CONTROL is held, s"
    )
    pilot_speed_up_cm_s: int = spec(50, 20, 500, "PILOT_SPEED_UP: full-stick climb rate, cm/s")
    pilot_speed_dn_cm_s: int = spec(50, 20, 500, "PILOT_SPEED_DN: full-stick descent, cm/s")
    wpnav_speed_cm_s: float = spec(50.0, 10.0, 500.0, "WPNAV_SPEED: GUIDED position speed, cm/s")
    guided_velocity_timeout_s: float = spec(
        3.0, 0.1, 10.0, "GUIDED velocity target timeout (ArduSub constant), s"
    )
    telemetry_default_hz: float = spec(
        2.0, 0.0, 50.0, "stream rate of each telemetry message before any request, Hz"
    )
    position_gain_1_s: float = spec(0.8, 0.05, 10.0, "position / depth hold P gain, 1/s")
    yaw_gain_1_s: float = spec(1.5, 0.05, 10.0, "GUIDED yaw target P gain, 1/s")
    origin_lat_deg: float = spec(63.44, -90.0, 90.0, "EKF origin latitude, deg")
    origin_lon_deg: float = spec(10.40, -180.0, 180.0, "EKF origin longitude, deg")
    battery_v: float = spec(15.8, 0.0, 60.0, "reported battery voltage, V")
    battery_low_v: float = spec(
        13.5, 0.0, 60.0, "battery voltage reported while the battery fault is on, V"
    )

    def __post_init__(self) -> None:
        if self.sysid == self.gcs_sysid:
            raise ValueError(
                f"SimAutopilotConfig: sysid and gcs_sysid must differ, found both {self.sysid}"
            )

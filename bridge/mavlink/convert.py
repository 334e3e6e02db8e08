"""MAVLink integer scalings <-> SI units: the one converter for the MAVLink boundary.

MAVLink packs many quantities as scaled integers (degE7, mm, cm/s, cdeg, mV, us intervals).
Every such conversion in the project goes through this module, so the scale factors live in one
place and each has a round-trip test. Frames are not changed here: MAVLink and the project are
both NED/FRD inside (``fishaware.frames`` handles ENU/FLU for ROS).
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6_378_137.0
"""WGS-84 equatorial radius, m (the flat-earth offsets ArduPilot uses near its origin)."""

INT16_MAX = 32767


def deg_to_dege7(deg: float) -> int:
    """Degrees -> MAVLink degE7 integer (lat/lon)."""
    return round(deg * 1e7)


def dege7_to_deg(dege7: int) -> float:
    """MAVLink degE7 integer -> degrees."""
    return dege7 * 1e-7


def m_to_mm(m: float) -> int:
    """Metres -> integer millimetres (GLOBAL_POSITION_INT alt, relative_alt)."""
    return round(m * 1000.0)


def mm_to_m(mm: int) -> float:
    """Integer millimetres -> metres."""
    return mm / 1000.0


def m_s_to_cm_s(v_m_s: float) -> int:
    """m/s -> integer cm/s, clipped to int16 (GLOBAL_POSITION_INT vx, vy, vz)."""
    return max(-INT16_MAX, min(INT16_MAX, round(v_m_s * 100.0)))


def cm_s_to_m_s(v_cm_s: int) -> float:
    """Integer cm/s -> m/s."""
    return v_cm_s / 100.0


def depth_m_to_relative_alt_mm(depth_m: float) -> int:
    """Depth (positive down) -> GLOBAL_POSITION_INT.relative_alt (mm, negative under water)."""
    return -m_to_mm(depth_m)


def relative_alt_mm_to_depth_m(relative_alt_mm: int) -> float:
    """GLOBAL_POSITION_INT.relative_alt (mm above home) -> depth, m (positive down)."""
    return -mm_to_m(relative_alt_mm)


def heading_rad_to_cdeg(yaw_rad: float) -> int:
    """NED yaw (rad, any range) -> heading in centidegrees 0..35999 (GLOBAL_POSITION_INT.hdg)."""
    return round(math.degrees(yaw_rad) * 100.0) % 36000


def cdeg_to_heading_rad(hdg_cdeg: int) -> float:
    """Heading in centidegrees -> NED yaw in [-pi, pi), rad (65535 means unknown -> NaN)."""
    if hdg_cdeg == 65535:
        return math.nan
    yaw = math.radians(hdg_cdeg / 100.0)
    return (yaw + math.pi) % (2.0 * math.pi) - math.pi


def heading_rad_to_deg_int(yaw_rad: float) -> int:
    """NED yaw (rad) -> integer degrees 0..359 (VFR_HUD.heading)."""
    return round(math.degrees(yaw_rad)) % 360


def hz_to_interval_us(rate_hz: float) -> int:
    """Message rate -> MAV_CMD_SET_MESSAGE_INTERVAL interval (us); 0 Hz -> -1 (disable)."""
    if rate_hz <= 0.0:
        return -1
    return round(1e6 / rate_hz)


def interval_us_to_hz(interval_us: float) -> float:
    """MAV_CMD_SET_MESSAGE_INTERVAL interval (us) -> rate, Hz; -1 (disabled) -> 0 Hz.

    Raises:
        ValueError: for 0 (means "default rate", which has no fixed value) or other negatives.
    """
    if interval_us == -1:
        return 0.0
    if interval_us <= 0:
        raise ValueError(f"message interval: expected -1 or > 0 us, found {interval_us}")
    return 1e6 / interval_us


def volts_to_mv(volts: float) -> int:
    """Battery voltage -> SYS_STATUS.voltage_battery, mV (uint16)."""
    return max(0, min(65535, round(volts * 1000.0)))


def mv_to_volts(mv: int) -> float:
    """SYS_STATUS.voltage_battery, mV -> volts (65535 means unknown -> NaN)."""
    return math.nan if mv == 65535 else mv / 1000.0


def ned_to_latlon(
    origin_lat_deg: float, origin_lon_deg: float, north_m: float, east_m: float
) -> tuple[float, float]:
    """Offset a position north/east of an origin into latitude/longitude, degrees.

    Flat-earth (equirectangular) approximation, as ArduPilot's ``Location::offset``; accurate
    to millimetres over a net pen.
    """
    lat = origin_lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    scale = math.cos(math.radians(origin_lat_deg))
    lon = origin_lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * scale))
    return lat, lon


def latlon_to_ned(
    origin_lat_deg: float, origin_lon_deg: float, lat_deg: float, lon_deg: float
) -> tuple[float, float]:
    """Inverse of ``ned_to_latlon``: north/east offset of ``lat/lon`` from the origin, m."""
    north = math.radians(lat_deg - origin_lat_deg) * EARTH_RADIUS_M
    scale = math.cos(math.radians(origin_lat_deg))
    east = math.radians(lon_deg - origin_lon_deg) * EARTH_RADIUS_M * scale
    return north, east


def encode_flight_sw_version(major: int, minor: int, patch: int, kind: int = 255) -> int:
    """AUTOPILOT_VERSION.flight_sw_version: ``major << 24 | minor << 16 | patch << 8 | kind``.

    ``kind`` is FIRMWARE_VERSION_TYPE (255 = official release).
    """
    for name, v in (("major", major), ("minor", minor), ("patch", patch), ("kind", kind)):
        if not 0 <= v <= 255:
            raise ValueError(f"flight_sw_version.{name}: expected 0..255, found {v}")
    return (major << 24) | (minor << 16) | (patch << 8) | kind


def decode_flight_sw_version(value: int) -> tuple[int, int, int, int]:
    """Inverse of ``encode_flight_sw_version``: ``(major, minor, patch, kind)``."""
    return (value >> 24) & 0xFF, (value >> 16) & 0xFF, (value >> 8) & 0xFF, value & 0xFF

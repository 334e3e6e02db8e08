"""Velocity command <-> MANUAL_CONTROL sticks for the ALT_HOLD path (pure, reversible)."""

from __future__ import annotations

import math

import numpy as np

from bridge.mavlink.config import StickMapping
from fishaware.frames import FloatArray

NEUTRAL = (0, 0, 500, 0)


def _clip(v: float, lo: int, hi: int) -> int:
    return int(max(lo, min(hi, round(v))))


def velocity_to_sticks(
    body_velocity_m_s: FloatArray, yaw_rate_rad_s: float, m: StickMapping
) -> tuple[int, int, int, int]:
    """MANUAL_CONTROL ``(x, y, z, r)`` for a body FRD velocity and a yaw rate (StickMapping)."""
    u, v, w = (float(c) for c in body_velocity_m_s)
    x = _clip(1000.0 * u / m.surge_full_m_s, -1000, 1000)
    y = _clip(1000.0 * v / m.sway_full_m_s, -1000, 1000)
    r = _clip(1000.0 * math.degrees(yaw_rate_rad_s) / m.yaw_full_deg_s, -1000, 1000)
    frac = min(1.0, abs(w) / m.heave_full_m_s)
    if frac < 1e-3:
        z = 500
    else:
        offset = m.throttle_deadzone + (500 - m.throttle_deadzone) * frac
        z = _clip(500 - offset if w > 0 else 500 + offset, 0, 1000)  # down positive -> z < 500
    return x, y, z, r


def sticks_to_velocity(
    sticks: tuple[int, int, int, int], m: StickMapping
) -> tuple[FloatArray, float]:
    """Inverse of ``velocity_to_sticks`` (inside the deadzone heave is 0)."""
    x, y, z, r = sticks
    dz = m.throttle_deadzone
    if z > 500 + dz:
        w = -m.heave_full_m_s * (z - 500 - dz) / (500 - dz)
    elif z < 500 - dz:
        w = m.heave_full_m_s * (500 - dz - z) / (500 - dz)
    else:
        w = 0.0
    v = np.array([m.surge_full_m_s * x / 1000.0, m.sway_full_m_s * y / 1000.0, w])
    return v, math.radians(m.yaw_full_deg_s * r / 1000.0)

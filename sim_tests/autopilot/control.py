"""How each ArduSub mode turns its inputs into a body velocity and yaw-rate demand.

Pure functions over plain numbers, so each mode's law is testable without MAVLink. The vehicle
(``sim_tests.vehicle.SimVehicle``) then adds thruster lag and the horizontal tracking shortfall.
Sticks map to velocity as fractions of the vehicle's limits: a kinematic stand-in for ArduSub's
thrust mixing, which on a real vehicle also lands roughly proportional to stick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fishaware.frames import FloatArray, wrap_angle

NEUTRAL_STICKS = (0, 0, 500, 0)


@dataclass(frozen=True, slots=True)
class Limits:
    """Vehicle limits the sticks are scaled against.

    Attributes:
        surge_m_s, sway_m_s, heave_m_s: full-stick speeds, m/s.
        yaw_rate_rad_s: full-stick yaw rate, rad/s.
        climb_m_s, descend_m_s: PILOT_SPEED_UP / PILOT_SPEED_DN, m/s.
        throttle_deadzone: THR_DZ, in MANUAL_CONTROL z units either side of 500.
    """

    surge_m_s: float
    sway_m_s: float
    heave_m_s: float
    yaw_rate_rad_s: float
    climb_m_s: float
    descend_m_s: float
    throttle_deadzone: float


def world_to_body(v_world: FloatArray, yaw_rad: float) -> FloatArray:
    """Rotate a world NED vector into heading-aligned body axes (level vehicle)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1], v_world[2]])


def climb_rate_from_throttle(z: float, lim: Limits) -> float:
    """ALT_HOLD pilot climb demand (down positive, m/s) from MANUAL_CONTROL z (0..1000).

    As ArduSub's ``get_pilot_desired_climb_rate``: a deadzone of THR_DZ around 500, then
    linear to PILOT_SPEED_UP at 1000 and PILOT_SPEED_DN at 0. Returns 0 inside the deadzone.
    """
    top, bottom = 500.0 + lim.throttle_deadzone, 500.0 - lim.throttle_deadzone
    if z > top:
        return -lim.climb_m_s * (z - top) / (1000.0 - top)
    if z < bottom:
        return lim.descend_m_s * (bottom - z) / bottom
    return 0.0


def stick_body_velocity(sticks: tuple[int, int, int, int], lim: Limits) -> tuple[FloatArray, float]:
    """Horizontal body velocity (heave left 0) and yaw rate from sticks x, y, z, r."""
    x, y, _, r = (max(-1000, min(1000, s)) for s in sticks)
    v = np.array([lim.surge_m_s * x / 1000.0, lim.sway_m_s * y / 1000.0, 0.0])
    return v, lim.yaw_rate_rad_s * r / 1000.0


def manual_heave(z: float, lim: Limits) -> float:
    """MANUAL / STABILIZE: throttle straight to vertical speed (down positive), no hold."""
    return -lim.heave_m_s * (max(0.0, min(1000.0, z)) - 500.0) / 500.0


def hold_axis(target: float, current: float, gain_1_s: float, limit: float) -> float:
    """P-controller on one position axis with a speed limit (down/north/east positive)."""
    return float(np.clip(gain_1_s * (target - current), -limit, limit))


def hold_position_xy(
    target_m: FloatArray, position_m: FloatArray, gain_1_s: float, speed_m_s: float
) -> FloatArray:
    """World north/east velocity steering to ``target_m`` with a speed limit (z left 0)."""
    err = np.asarray(target_m[:2], dtype=float) - position_m[:2]
    v = gain_1_s * err
    n = float(np.linalg.norm(v))
    if n > speed_m_s:
        v = v * (speed_m_s / n)
    return np.array([v[0], v[1], 0.0])


def heading_rate(
    target_yaw_rad: float, yaw_rad: float, gain_1_s: float, limit_rad_s: float
) -> float:
    """Yaw rate steering the heading to ``target_yaw_rad`` along the shortest way."""
    err = float(wrap_angle(target_yaw_rad - yaw_rad))
    return float(np.clip(gain_1_s * err, -limit_rad_s, limit_rad_s))

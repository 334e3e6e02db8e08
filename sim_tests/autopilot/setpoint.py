"""SET_POSITION_TARGET_LOCAL_NED as ArduSub's GUIDED mode reads it (ARDUSUB.md).

A pure function of the message fields and the vehicle's current position and heading, so the
type_mask and frame semantics are unit-testable without a socket.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fishaware.frames import FloatArray

FRAME_LOCAL_NED = 1
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
FRAME_BODY_FRD = 12
ACCEPTED_FRAMES = frozenset(
    {FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED, FRAME_BODY_FRD}
)
_BODY_FRAMES = frozenset({FRAME_BODY_NED, FRAME_BODY_OFFSET_NED, FRAME_BODY_FRD})
_OFFSET_FRAMES = frozenset({FRAME_LOCAL_OFFSET_NED, *_BODY_FRAMES})

POS_IGNORE = 0b0000_0000_0111
VEL_IGNORE = 0b0000_0011_1000
ACC_IGNORE = 0b0001_1100_0000
YAW_IGNORE = 0b0100_0000_0000
YAW_RATE_IGNORE = 0b1000_0000_0000


@dataclass(frozen=True, slots=True)
class GuidedTarget:
    """What one accepted setpoint asks of GUIDED mode, in world NED.

    Attributes:
        position_m: (3,) target position, or None for a velocity-only target.
        velocity_m_s: (3,) target (or feed-forward) velocity, zeros for position-only.
        has_velocity: the message carried a velocity (it then times out after 3 s).
        yaw_rad: heading target, or None.
        yaw_rate_rad_s: yaw rate target (no timeout), or None.
    """

    position_m: FloatArray | None
    velocity_m_s: FloatArray
    has_velocity: bool
    yaw_rad: float | None
    yaw_rate_rad_s: float | None


def _rotate_xy(v: FloatArray, yaw_rad: float) -> FloatArray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def parse_setpoint(
    frame: int,
    type_mask: int,
    position: tuple[float, float, float],
    velocity: tuple[float, float, float],
    yaw_rad: float,
    yaw_rate_rad_s: float,
    vehicle_position_m: FloatArray,
    vehicle_yaw_rad: float,
) -> GuidedTarget | None:
    """Interpret one SET_POSITION_TARGET_LOCAL_NED; None where ArduSub ignores it.

    Ignored: frames other than 1/7/8/9/12; any acceleration-ignore bit missing (ArduSub
    tests ``type_mask & ACC_IGNORE``); neither position nor velocity used; non-finite values.
    Body frames rotate by the current heading; offset and body frames add the current position.
    """
    if frame not in ACCEPTED_FRAMES:
        return None
    pos_ignore = bool(type_mask & POS_IGNORE)
    vel_ignore = bool(type_mask & VEL_IGNORE)
    acc_ignore = bool(type_mask & ACC_IGNORE)
    if not acc_ignore or (pos_ignore and vel_ignore):
        return None
    values = [*position, *velocity, yaw_rad, yaw_rate_rad_s]
    if not all(math.isfinite(v) for v in values):
        return None
    pos: FloatArray | None = None
    if not pos_ignore:
        pos = np.array(position, dtype=float)
        if frame in _BODY_FRAMES:
            pos = _rotate_xy(pos, vehicle_yaw_rad)
        if frame in _OFFSET_FRAMES:
            pos = pos + vehicle_position_m
    vel = np.zeros(3)
    if not vel_ignore:
        vel = np.array(velocity, dtype=float)
        if frame in _BODY_FRAMES:
            vel = _rotate_xy(vel, vehicle_yaw_rad)
    yaw: float | None = None
    if not type_mask & YAW_IGNORE:
        yaw = yaw_rad + (vehicle_yaw_rad if frame == FRAME_BODY_OFFSET_NED else 0.0)
    rate = None if type_mask & YAW_RATE_IGNORE else yaw_rate_rad_s
    return GuidedTarget(pos, vel, not vel_ignore, yaw, rate)

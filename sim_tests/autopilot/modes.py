"""ArduSub flight modes (HEARTBEAT.custom_mode numbers) and what each needs."""

from __future__ import annotations

from enum import IntEnum


class SubMode(IntEnum):
    """ArduSub ``Mode::Number`` values (ARDUSUB.md)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    CIRCLE = 7
    SURFACE = 9
    POSHOLD = 16
    MANUAL = 19
    MOTOR_DETECT = 20
    SURFTRAK = 21


SUPPORTED: frozenset[SubMode] = frozenset(
    {
        SubMode.STABILIZE,
        SubMode.ALT_HOLD,
        SubMode.GUIDED,
        SubMode.SURFACE,
        SubMode.POSHOLD,
        SubMode.MANUAL,
    }
)
"""Modes the simulator implements; others are refused with MAV_RESULT_FAILED."""

REQUIRES_POSITION: frozenset[SubMode] = frozenset({SubMode.GUIDED, SubMode.POSHOLD})
"""Modes refused (MAV_RESULT_FAILED, 4) until the EKF has a horizontal position."""

PILOT_MODES: frozenset[SubMode] = frozenset(
    {SubMode.MANUAL, SubMode.STABILIZE, SubMode.ALT_HOLD, SubMode.POSHOLD}
)
"""Modes in which MANUAL_CONTROL sticks move the vehicle."""

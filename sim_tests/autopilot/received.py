"""What reached the simulated autopilot: every command-bearing message, counted at the vehicle.

Closed-loop and ROS tests ask it questions such as "after the pilot's mode change at t, how many
velocity setpoints or sticks from our controller reached the autopilot?" The answer counts what
arrived on the wire, whether or not the autopilot then acted on it (a setpoint outside GUIDED is
counted and ignored, as ArduSub ignores it).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

COMMAND_KINDS = frozenset(
    {
        "MANUAL_CONTROL",
        "SET_POSITION_TARGET_LOCAL_NED",
        "COMMAND_LONG",
        "COMMAND_INT",
        "SET_MODE",
    }
)
"""The message types that can move the vehicle or change its state."""
MOTION_KINDS = frozenset({"MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED"})
"""Sticks and setpoints: what must stop reaching the vehicle after a pilot takes over."""
_VEL_IGNORE = 0b0000_0011_1000
_YAW_RATE_IGNORE = 0b1000_0000_0000


@dataclass(frozen=True, slots=True)
class ReceivedCommand:
    """One command-bearing message as the autopilot received it.

    Attributes:
        stamp_s: the autopilot's sim time when it read the message, s.
        kind: MAVLink message type, e.g. "MANUAL_CONTROL".
        src_system, src_component: the sender's ids.
        sticks: MANUAL_CONTROL (x, y, z, r) (z 500 neutral), else None.
        velocity_m_s: SET_POSITION_TARGET_LOCAL_NED (vx, vy, vz) in the message's frame, m/s,
            when its type_mask uses velocity, else None.
        yaw_rate_rad_s: the setpoint's yaw rate when its type_mask uses it, else None.
        command: COMMAND_LONG/INT command id, else None.
        mode: the custom mode asked for by SET_MODE or MAV_CMD_DO_SET_MODE, else None.
    """

    stamp_s: float
    kind: str
    src_system: int
    src_component: int
    sticks: tuple[int, int, int, int] | None = None
    velocity_m_s: tuple[float, float, float] | None = None
    yaw_rate_rad_s: float | None = None
    command: int | None = None
    mode: int | None = None


def _from_message(msg: Any, stamp_s: float) -> ReceivedCommand:
    kind = msg.get_type()
    ids = (stamp_s, kind, int(msg.get_srcSystem()), int(msg.get_srcComponent()))
    if kind == "MANUAL_CONTROL":
        return ReceivedCommand(*ids, sticks=(int(msg.x), int(msg.y), int(msg.z), int(msg.r)))
    if kind == "SET_POSITION_TARGET_LOCAL_NED":
        mask = int(msg.type_mask)
        vel = None if mask & _VEL_IGNORE else (float(msg.vx), float(msg.vy), float(msg.vz))
        rate = None if mask & _YAW_RATE_IGNORE else float(msg.yaw_rate)
        return ReceivedCommand(*ids, velocity_m_s=vel, yaw_rate_rad_s=rate)
    if kind == "SET_MODE":
        return ReceivedCommand(*ids, mode=int(msg.custom_mode))
    command = int(msg.command)
    mode = None
    if command == 176:  # MAV_CMD_DO_SET_MODE: param2 is the custom mode
        with_mode = float(msg.param2)
        mode = int(with_mode) if math.isfinite(with_mode) else None
    return ReceivedCommand(*ids, command=command, mode=mode)


class CommandLog:
    """The newest ``max_records`` command-bearing messages, oldest first.

    Args:
        max_records: how many records to keep (older ones are dropped), so a simulated
            autopilot served for hours keeps bounded memory (20 messages/s for 2.7 h).
    """

    def __init__(self, max_records: int = 200_000) -> None:
        self._records: deque[ReceivedCommand] = deque(maxlen=max_records)

    def record(self, msg: Any, stamp_s: float) -> None:
        """Keep ``msg`` if it is command-bearing (``COMMAND_KINDS``); ignore anything else."""
        if msg.get_type() in COMMAND_KINDS:
            self._records.append(_from_message(msg, stamp_s))

    def received(
        self,
        kind: str | Iterable[str] | None = None,
        since_s: float = -math.inf,
        until_s: float = math.inf,
        src_system: int | None = None,
        src_component: int | None = None,
    ) -> list[ReceivedCommand]:
        """Records of ``kind`` (a type, several, or None: all) stamped in [since_s, until_s].

        Optionally only those from one sender (system and/or component id); oldest first.

        Raises:
            ValueError: for a kind that is not in ``COMMAND_KINDS`` (a typo would count zero).
        """
        kinds = _kinds(kind)
        return [
            r
            for r in list(self._records)
            if r.kind in kinds
            and since_s <= r.stamp_s <= until_s
            and (src_system is None or r.src_system == src_system)
            and (src_component is None or r.src_component == src_component)
        ]

    def count(
        self,
        kind: str | Iterable[str] | None = None,
        since_s: float = -math.inf,
        until_s: float = math.inf,
        src_system: int | None = None,
        src_component: int | None = None,
    ) -> int:
        """How many records ``received`` would return for the same arguments."""
        return len(self.received(kind, since_s, until_s, src_system, src_component))

    def __len__(self) -> int:
        return len(self._records)


def _kinds(kind: str | Iterable[str] | None) -> frozenset[str]:
    if kind is None:
        return COMMAND_KINDS
    kinds = frozenset({kind} if isinstance(kind, str) else kind)
    unknown = sorted(kinds - COMMAND_KINDS)
    if unknown:
        raise ValueError(
            f"received: kind expected among {', '.join(sorted(COMMAND_KINDS))}, found "
            f"{', '.join(unknown)}"
        )
    return kinds

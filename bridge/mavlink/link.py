"""What the runtime needs of a vehicle link, whatever is behind it (ArduSub, simulator, log)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from fishaware.types import VehicleState, VelocityCommand


class LinkError(RuntimeError):
    """A link operation failed; the message names the URL, what was expected and what came."""


class CommandPath(Enum):
    """How velocity reaches the vehicle."""

    GUIDED = "guided"
    """GUIDED + SET_POSITION_TARGET_LOCAL_NED velocity setpoints (needs a position estimate)."""
    MANUAL_CONTROL = "manual_control"
    """ALT_HOLD + MANUAL_CONTROL sticks (depth hold only: works without DVL/USBL)."""
    NONE = "none"
    """The vehicle's mode takes no commands (e.g. SURFACE): nothing is sent."""


@dataclass(frozen=True, slots=True)
class LinkStatus:
    """Health of the link at one instant.

    Attributes:
        url: the connection URL.
        up: the autopilot was heard within the link timeout.
        last_heard_s: clock time of the last message from the autopilot, s (-inf if never).
        losses: times the link was lost.
        reconnects: times it came back after a loss.
        reopens: times the connection was reopened while lost.
        rejected_sysid: messages dropped for coming from another system id.
        bad_packets: undecodable or badly signed packets.
        withheld: commands not sent because the link was down (or read-only).
        replay: the link reads a recorded .tlog.
    """

    url: str
    up: bool
    last_heard_s: float
    losses: int
    reconnects: int
    reopens: int
    rejected_sysid: int
    bad_packets: int
    withheld: int
    replay: bool


class VehicleLink(Protocol):
    """A vehicle the runtime can command: live ArduSub, the simulator, or a recorded .tlog.

    ``send_velocity`` and ``stop`` return False (and send nothing) when the autopilot has not
    been heard within the link timeout, or the mode takes no commands.
    """

    url: str

    def connect(self, timeout_s: float | None = None) -> None:
        """Open the link and wait for the autopilot's heartbeat (LinkError on timeout)."""
        ...

    def close(self) -> None:
        """Stop the link's threads and close the connection."""
        ...

    def send_velocity(self, cmd: VelocityCommand) -> bool:
        """Command a velocity and yaw rate on the active path."""
        ...

    def stop(self) -> bool:
        """Zero velocity and yaw rate on the active path."""
        ...

    def latest_state(self, max_age_s: float) -> VehicleState | None:
        """Newest telemetry, or None when attitude or depth is older than ``max_age_s``."""
        ...

    def arm(self, timeout_s: float | None = None) -> None:
        """Arm, confirmed by COMMAND_ACK and heartbeat (LinkError otherwise)."""
        ...

    def disarm(self, timeout_s: float | None = None) -> None:
        """Disarm, confirmed by COMMAND_ACK and heartbeat (LinkError otherwise)."""
        ...

    def set_mode(self, mode: str, timeout_s: float | None = None) -> None:
        """Change mode by name, confirmed by COMMAND_ACK and heartbeat (LinkError otherwise)."""
        ...

    def engage(self, timeout_s: float | None = None) -> CommandPath:
        """Choose the command path (GUIDED if possible, else ALT_HOLD), switch to it, arm."""
        ...

    def command_path(self) -> CommandPath:
        """The path ``send_velocity`` uses in the vehicle's current mode."""
        ...

    def status(self) -> LinkStatus:
        """Link health counters."""
        ...

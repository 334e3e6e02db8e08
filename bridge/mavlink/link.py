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
    """Nothing is sent: the link is not engaged in the vehicle's current mode (never engaged,
    disengaged, or released by a pilot's mode change, a disarm, a failsafe or a reboot)."""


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
        not_engaged: commands not sent because the link was not engaged in the vehicle's mode.
        engaged_mode: the mode the last engage chose (None before any).
        release_reason: why the link sends nothing but heartbeats (None while engaged).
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
    not_engaged: int = 0
    engaged_mode: str | None = None
    release_reason: str | None = None


class VehicleLink(Protocol):
    """A vehicle the runtime can command: live ArduSub, the simulator, or a recorded .tlog.

    ``send_velocity`` and ``stop`` return False (and send nothing) when the autopilot has not
    been heard within the link timeout, or the link is not engaged in the vehicle's current
    mode: after ``engage()`` the link is released, sending nothing but its GCS heartbeat (no
    commands, no keepalive), once the vehicle is seen disarmed or in another mode, or after
    ``disengage()``, until the next ``engage()``.
    """

    url: str

    @property
    def engaged_mode(self) -> str | None:
        """The mode the last ``engage()`` chose, e.g. ``"GUIDED"`` (None before any)."""
        ...

    @property
    def release_reason(self) -> str | None:
        """Why the link sends no commands (None while engaged), e.g. a pilot's mode change."""
        ...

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

    def disengage(
        self, disarm: bool = True, timeout_s: float | None = None, force: bool = False
    ) -> bool:
        """One zero command, release, then disarm unless ``disarm`` is False (LinkError)."""
        ...

    def command_path(self) -> CommandPath:
        """The path ``send_velocity`` uses now (NONE unless engaged in the vehicle's mode)."""
        ...

    def status(self) -> LinkStatus:
        """Link health counters."""
        ...

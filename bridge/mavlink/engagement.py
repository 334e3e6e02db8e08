"""Whether the link may command the vehicle: engaged in one mode, or released (and why).

ArduSub takes MANUAL_CONTROL from sysid 255 on any component, so a pilot's QGroundControl and
this controller share one voice (``shared/ARDUSUB.md``). The link therefore sends sticks,
setpoints and the keepalive only between ``engage()`` and the first sign that the vehicle is
no longer ours: telemetry showing it disarmed or in a mode other than the one engaged (pilot
override, failsafe, reboot), or an explicit ``disengage()``. It then stays released, sending
nothing but its GCS heartbeat, until the next ``engage()``. Pure state, no I/O; the link holds
its lock around every call.
"""

from __future__ import annotations

from dataclasses import dataclass

NOT_ENGAGED = "not engaged"
DISENGAGED = "disengaged"


@dataclass(slots=True)
class Engagement:
    """The link's engaged state.

    Attributes:
        mode: the mode the last engage chose (``"GUIDED"``, ``"ALT_HOLD"``); kept after a
            release so a status can say what was left; None before any engage has chosen.
        engaging: an engage sequence is under way (mode switch, zero command, arm): the
            keepalive runs, and telemetry still showing the old mode or disarmed releases
            nothing.
        release_reason: why the link is released (None while engaging or engaged).
    """

    mode: str | None = None
    engaging: bool = False
    release_reason: str | None = NOT_ENGAGED

    @property
    def active(self) -> bool:
        """Engaging or engaged: the MANUAL_CONTROL keepalive runs."""
        return self.release_reason is None

    def commands(self, vehicle_mode: str) -> bool:
        """Whether velocity may be sent now: active and the vehicle is in the engaged mode."""
        return self.active and self.mode is not None and vehicle_mode == self.mode

    def begin(self) -> None:
        """Start an engage sequence (keepalive on, no mode chosen yet)."""
        self.mode = None
        self.engaging = True
        self.release_reason = None

    def chose(self, mode: str) -> None:
        """The engage sequence switched the vehicle to ``mode``: commands go out in it."""
        self.mode = mode

    def finish(self, vehicle_mode: str, armed: bool) -> str | None:
        """End the engage sequence; from now on telemetry can release (see ``observe``)."""
        self.engaging = False
        return self.observe(vehicle_mode, armed)

    def observe(self, vehicle_mode: str, armed: bool) -> str | None:
        """Fold in one heartbeat; returns the release reason when this one released the link."""
        if not self.active or self.engaging or self.mode is None:
            return None
        if not armed:
            why = f"vehicle disarmed (engaged {self.mode})"
        elif vehicle_mode != self.mode:
            why = f"vehicle in {vehicle_mode} (engaged {self.mode})"
        else:
            return None
        self.release_reason = why
        return why

    def release(self, why: str) -> bool:
        """Release for ``why`` (disengage, failed engage); False if already released."""
        self.engaging = False
        if not self.active:
            return False
        self.release_reason = why
        return True

"""Which ArduSub failsafes the telemetry shows, each named with the evidence (pure, no I/O).

ArduSub reports a failsafe three ways (``shared/ARDUSUB.md``, ``ArduSub/failsafe.cpp``,
``GCS_MAVLink_Sub.cpp``): HEARTBEAT.system_status is CRITICAL while the pilot-input, GCS, EKF,
battery or terrain failsafe is raised; SYS_STATUS clears the health bit of a failed depth
sensor, EKF/AHRS or battery; and each failsafe sends its STATUSTEXT when raised ("Lost manual
control", "Leak Detected", ...). Leak, crash and depth-sensor failsafes do not change
system_status, so their texts count whenever they were seen; the texts of the CRITICAL kinds
count only while system_status is still CRITICAL (ArduSub sends no text when they clear).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from bridge.mavlink.telemetry import StatusText, TelemetryState

MAV_STATE_CRITICAL = 5
MAV_STATE_NAMES = {
    0: "UNINIT",
    1: "BOOT",
    2: "CALIBRATING",
    3: "STANDBY",
    4: "ACTIVE",
    5: "CRITICAL",
    6: "EMERGENCY",
    7: "POWEROFF",
    8: "FLIGHT_TERMINATION",
}


class FailsafeKind(Enum):
    """The failsafes ArduSub has, by the name a pilot knows them by."""

    PILOT_INPUT = "pilot input"
    GCS = "GCS heartbeat"
    EKF = "EKF"
    BATTERY = "battery"
    TERRAIN = "terrain"
    LEAK = "leak"
    DEPTH_SENSOR = "depth sensor"
    CRASH = "crash"
    INTERNAL_PRESSURE = "internal pressure"
    INTERNAL_TEMPERATURE = "internal temperature"
    RC = "RC receiver"
    GEOFENCE = "geofence"
    UNNAMED = "unnamed"


CRITICAL_KINDS = frozenset(
    {
        FailsafeKind.PILOT_INPUT,
        FailsafeKind.GCS,
        FailsafeKind.EKF,
        FailsafeKind.BATTERY,
        FailsafeKind.TERRAIN,
    }
)
"""ArduSub's ``any_failsafe_triggered()``: the failsafes that make system_status CRITICAL."""


@dataclass(frozen=True, slots=True)
class Failsafe:
    """One failsafe the vehicle reports, and what showed it."""

    kind: FailsafeKind
    evidence: str

    def describe(self) -> str:
        """E.g. "leak failsafe (STATUSTEXT 'Leak Detected')"."""
        return f"{self.kind.value} failsafe ({self.evidence})"


# STATUSTEXT fragments (lower case) ArduSub sends when a failsafe is raised, and when cleared.
_RAISED: tuple[tuple[str, FailsafeKind], ...] = (
    ("lost manual control", FailsafeKind.PILOT_INPUT),
    ("heartbeat lost", FailsafeKind.GCS),
    ("ekf bad", FailsafeKind.EKF),
    ("ekf variance", FailsafeKind.EKF),
    ("leak detected", FailsafeKind.LEAK),
    ("depth sensor error", FailsafeKind.DEPTH_SENSOR),
    ("crash detected", FailsafeKind.CRASH),
    ("internal pressure critical", FailsafeKind.INTERNAL_PRESSURE),
    ("internal temperature critical", FailsafeKind.INTERNAL_TEMPERATURE),
    ("failsafe terrain", FailsafeKind.TERRAIN),
    ("rc failsafe", FailsafeKind.RC),
)
_CLEARED: tuple[tuple[str, FailsafeKind], ...] = (
    ("gcs failsafe cleared", FailsafeKind.GCS),
    ("radio failsafe cleared", FailsafeKind.RC),
)

# SYS_STATUS bits (MAV_SYS_STATUS_SENSOR) whose lost health is a failsafe, and the others that
# are worth a warning (a compass indoors, logging) but are not a failsafe by themselves.
_FAILSAFE_BITS: tuple[tuple[int, FailsafeKind, str], ...] = (
    (0x8, FailsafeKind.DEPTH_SENSOR, "depth sensor (ABSOLUTE_PRESSURE)"),
    (0x200000, FailsafeKind.EKF, "AHRS/EKF"),
    (0x2000000, FailsafeKind.BATTERY, "BATTERY"),
    (0x100000, FailsafeKind.GEOFENCE, "GEOFENCE (breach)"),
    (0x10000, FailsafeKind.RC, "RC_RECEIVER"),
)
_OTHER_BITS: tuple[tuple[int, str], ...] = (
    (0x1, "3D_GYRO"),
    (0x2, "3D_ACCEL"),
    (0x4, "3D_MAG"),
    (0x20, "GPS"),
    (0x8000, "MOTOR_OUTPUTS"),
    (0x800000, "VISION_POSITION"),
    (0x1000000, "LOGGING"),
    (0x10000000, "PREARM_CHECK"),
)


def battery_text(text: str) -> bool:
    """AP_BattMonitor's "Battery 1 is low 13.50V used 0 mAh" (or "is critical")."""
    t = text.lower()
    return t.startswith("battery") and (" is low" in t or " is critical" in t)


def _text_kind(text: str) -> tuple[FailsafeKind | None, bool]:
    """(kind, raised) for a failsafe STATUSTEXT; (None, False) for any other text."""
    t = text.lower()
    for fragment, kind in _CLEARED:
        if fragment in t:
            return kind, False
    for fragment, kind in _RAISED:
        if fragment in t:
            return kind, True
    if battery_text(text):
        return FailsafeKind.BATTERY, True
    return None, False


def failsafes_seen(tel: TelemetryState, since_s: float) -> tuple[Failsafe, ...]:
    """The failsafes ``tel`` shows now, from STATUSTEXTs stamped at or after ``since_s``.

    One entry per kind, strongest evidence first (SYS_STATUS, then STATUSTEXT). A CRITICAL
    system_status that none of the CRITICAL kinds explains is an ``UNNAMED`` entry: on a
    vehicle nobody has sent sticks to since the link came up, that is usually the pilot-input
    failsafe whose text was sent before we listened.
    """
    critical = tel.heartbeat.system_status == MAV_STATE_CRITICAL
    found: dict[FailsafeKind, Failsafe] = {}
    bad = tel.sensors.unhealthy()
    for bit, kind, name in _FAILSAFE_BITS:
        if bad & bit:
            found.setdefault(kind, Failsafe(kind, f"SYS_STATUS: {name} unhealthy"))
    latest: dict[FailsafeKind, StatusText] = {}
    for t in list(tel.texts):  # a copy: the receiver thread appends
        if t.stamp_s < since_s:
            continue
        text_kind, raised = _text_kind(t.text)
        if text_kind is None:
            continue
        if raised:
            latest[text_kind] = t
        else:
            latest.pop(text_kind, None)
    for kind, t in latest.items():
        if kind in CRITICAL_KINDS and not critical:
            continue  # raised, then cleared: ArduSub says so only through system_status
        found.setdefault(kind, Failsafe(kind, f"STATUSTEXT '{t.text}'"))
    if critical and not CRITICAL_KINDS.intersection(found):
        found[FailsafeKind.UNNAMED] = Failsafe(
            FailsafeKind.UNNAMED,
            "HEARTBEAT system_status CRITICAL; no failsafe named in SYS_STATUS or STATUSTEXT",
        )
    return tuple(found.values())


def unhealthy_sensors(tel: TelemetryState) -> tuple[str, ...]:
    """SYS_STATUS sensors reported present and enabled but unhealthy that are not failsafes."""
    bad = tel.sensors.unhealthy()
    return tuple(name for bit, name in _OTHER_BITS if bad & bit)


def waits_for_sticks(found: tuple[Failsafe, ...]) -> bool:
    """True when the only failsafe is pilot input (named, or the unnamed CRITICAL status).

    Such a vehicle may simply have no RC receiver and nobody sending MANUAL_CONTROL yet.
    """
    kinds = {f.kind for f in found}
    return bool(kinds) and kinds <= {FailsafeKind.PILOT_INPUT, FailsafeKind.UNNAMED}

"""ArduSub's failsafes for the simulated autopilot, as ``ArduSub/failsafe.cpp`` runs them.

Each check reads the autopilot's time, parameters and injected faults, raises or clears one
failsafe flag, sends ArduSub's STATUSTEXT (with its severity) and takes the configured action
once, when the flag is raised (ArduSub "only acts once": arming while a failsafe is already
raised does not trigger its action again). ``FailsafeState.critical`` is ArduSub's
``any_failsafe_triggered()``, which makes HEARTBEAT.system_status CRITICAL: pilot input, GCS,
EKF and battery. Leak and depth-sensor failsafes do not change system_status on ArduSub; they
show in STATUSTEXT (and the depth sensor in SYS_STATUS health).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

from pymavlink import mavutil

from sim_tests.autopilot import control
from sim_tests.autopilot.modes import REQUIRES_POSITION, SubMode

if TYPE_CHECKING:
    from sim_tests.autopilot.endpoint import SimAutopilot

mav = mavutil.mavlink

FS_GCS_DISARM, FS_GCS_HOLD, FS_GCS_SURFACE = 2, 3, 4
FS_PILOT_DISARM = 2
FS_LEAK_SURFACE = 2
FS_EKF_DISARM = 2
BATT_ACTION_DISARM, BATT_ACTION_SURFACE = 2, 3

EKF_BAD_FOR_S = 2.0
"""ArduSub raises the EKF failsafe after 2 s of bad variances."""
GCS_WARN_PERIOD_S = 30.0
LEAK_WARN_PERIOD_S = 20.0
EKF_WARN_PERIOD_S = 20.0


class Fault(Enum):
    """Hardware faults a test (or ``sim-autopilot --fault``) switches on, one per failsafe."""

    LEAK = "leak"
    EKF = "ekf"
    DEPTH_SENSOR = "depth_sensor"
    BATTERY = "battery"


@dataclass(slots=True)
class FailsafeState:
    """ArduSub's ``failsafe`` flags and the faults feeding them.

    Attributes:
        pilot_input: no MANUAL_CONTROL from the GCS sysid for FS_PILOT_TIMEOUT (armed or not).
        gcs: GCS heartbeat lost for FS_GCS_TIMEOUT while armed.
        ekf: EKF variances bad for 2 s (the EKF fault).
        leak: the leak detector reports water (the leak fault).
        battery: the battery monitor failsafed (latched until reboot, as AP_BattMonitor).
        depth_sensor: the depth sensor failed (ArduSub's ``failsafe.sensor_health``).
        faults: injected faults, with the sim time each was switched on, s.
        last_warn_s: when each repeated warning was last sent, s.
    """

    pilot_input: bool = False
    gcs: bool = False
    ekf: bool = False
    leak: bool = False
    battery: bool = False
    depth_sensor: bool = False
    faults: dict[Fault, float] = field(default_factory=dict)
    last_warn_s: dict[str, float] = field(default_factory=dict)

    @property
    def critical(self) -> bool:
        """ArduSub's ``any_failsafe_triggered()``: HEARTBEAT.system_status is CRITICAL."""
        return self.pilot_input or self.gcs or self.ekf or self.battery

    def warn_due(self, key: str, now_s: float, period_s: float) -> bool:
        """Whether a repeated warning is due (first time: at once), and mark it sent."""
        if now_s - self.last_warn_s.get(key, -math.inf) <= period_s:
            return False
        self.last_warn_s[key] = now_s
        return True


def check_all(ap: SimAutopilot) -> None:
    """Run every failsafe check once, in ArduSub's scheduler order."""
    _check_depth_sensor(ap)
    _check_ekf(ap)
    _check_battery(ap)
    _check_pilot_input(ap)
    _check_leak(ap)
    _check_gcs(ap)


def _check_gcs(ap: SimAutopilot) -> None:
    fs = ap.failsafe
    action = int(ap.params.get("FS_GCS_ENABLE"))
    if action == 0 or ap.gcs_last_seen_s is None:
        return  # disabled, or never heard a GCS: nothing to lose
    if ap.now_s - ap.gcs_last_seen_s < ap.params.get("FS_GCS_TIMEOUT"):
        fs.gcs = False
        return
    if fs.warn_due("gcs", ap.now_s, GCS_WARN_PERIOD_S):
        ap.event(f"MYGCS: {ap.params.gcs_sysid}, heartbeat lost", mav.MAV_SEVERITY_WARNING)
    if fs.gcs or not ap.armed:
        return
    fs.gcs = True
    if action == FS_GCS_DISARM:
        ap.disarm("GCS failsafe")
    elif action == FS_GCS_HOLD:
        ap.set_mode(SubMode.ALT_HOLD)
    elif action == FS_GCS_SURFACE:
        ap.set_mode(SubMode.SURFACE)


def _check_pilot_input(ap: SimAutopilot) -> None:
    fs = ap.failsafe
    action = int(ap.params.get("FS_PILOT_INPUT"))
    if action == 0:
        fs.pilot_input = False
        return
    if ap.now_s < ap.last_pilot_input_s + ap.params.get("FS_PILOT_TIMEOUT"):
        fs.pilot_input = False
        return
    if fs.pilot_input:
        return  # only act once
    fs.pilot_input = True
    ap.event("Lost manual control", mav.MAV_SEVERITY_CRITICAL)
    ap.sticks = control.NEUTRAL_STICKS
    if action == FS_PILOT_DISARM:
        ap.disarm("pilot input failsafe")


def _check_leak(ap: SimAutopilot) -> None:
    fs = ap.failsafe
    action = int(ap.params.get("FS_LEAK_ENABLE"))
    if Fault.LEAK not in fs.faults or action == 0:
        fs.leak = False
        return
    if fs.warn_due("leak", ap.now_s, LEAK_WARN_PERIOD_S):
        ap.event("Leak Detected", mav.MAV_SEVERITY_CRITICAL)
    if fs.leak:
        return
    fs.leak = True
    if action == FS_LEAK_SURFACE and ap.armed:
        ap.set_mode(SubMode.SURFACE)


def _check_ekf(ap: SimAutopilot) -> None:
    fs = ap.failsafe
    action = int(ap.params.get("FS_EKF_ACTION"))
    bad_since = fs.faults.get(Fault.EKF)
    if action == 0 or bad_since is None or ap.now_s < bad_since + EKF_BAD_FOR_S:
        fs.ekf = False
        return
    if fs.ekf:
        return
    fs.ekf = True
    if fs.warn_due("ekf", ap.now_s, EKF_WARN_PERIOD_S):
        ap.event("EKF bad", mav.MAV_SEVERITY_WARNING)
    if action == FS_EKF_DISARM:
        ap.disarm("EKF failsafe")


def _check_depth_sensor(ap: SimAutopilot) -> None:
    fs = ap.failsafe
    if Fault.DEPTH_SENSOR not in fs.faults:
        fs.depth_sensor = False
        return
    if fs.depth_sensor:
        return  # only report once
    fs.depth_sensor = True
    ap.event("Depth sensor error!", mav.MAV_SEVERITY_CRITICAL)
    if ap.mode in (SubMode.ALT_HOLD, SubMode.SURFACE) or ap.mode in REQUIRES_POSITION:
        ap.set_mode(SubMode.MANUAL)


def _check_battery(ap: SimAutopilot) -> None:
    fs = ap.failsafe
    if fs.battery or Fault.BATTERY not in fs.faults:
        return  # latched once raised, as AP_BattMonitor's has_failsafed()
    fs.battery = True
    ap.event(f"Battery 1 is low {ap.battery_v():.2f}V used 0 mAh", mav.MAV_SEVERITY_WARNING)
    action = int(ap.params.get("BATT_FS_LOW_ACT"))
    if action == BATT_ACTION_DISARM:
        ap.disarm("battery failsafe")
    elif action == BATT_ACTION_SURFACE and ap.armed:
        ap.set_mode(SubMode.SURFACE)

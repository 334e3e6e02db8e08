"""The simulated ArduSub's failsafes and command log, stepped in sim time without sockets."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sim_tests.autopilot import SimAutopilot, SimAutopilotConfig
from sim_tests.autopilot.failsafe import Fault
from sim_tests.autopilot.modes import SubMode
from sim_tests.vehicle import SimVehicle, VehicleDynamicsConfig

mav = mavlink2
DT_S = 0.02
BOOT_S = 100.0
GEOFENCE = mav.MAV_SYS_STATUS_GEOFENCE
DEPTH = mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
AHRS = mav.MAV_SYS_STATUS_AHRS
BATTERY = mav.MAV_SYS_STATUS_SENSOR_BATTERY
RC = mav.MAV_SYS_STATUS_SENSOR_RC_RECEIVER


class _Buf:
    def write(self, b):
        pass


class Sim:
    """A SimAutopilot at sim time, with a GCS (sysid 255) that hands it decoded messages."""

    def __init__(self, position=True, **cfg):
        veh = SimVehicle(VehicleDynamicsConfig(), np.array([0.0, 0.0, 5.0]))
        self.ap = SimAutopilot(veh, position, SimAutopilotConfig(**cfg), boot_s=BOOT_S)
        self.t = BOOT_S
        self.gcs = mavlink2.MAVLink(_Buf(), srcSystem=255, srcComponent=190)

    def send(self, msg, src=None):
        mav_ = self.gcs if src is None else mavlink2.MAVLink(_Buf(), *src)
        msg.pack(mav_)  # sets the header (source ids) as on the wire
        self.ap.handle(msg)

    def sticks(self, x=0, y=0, z=500, r=0):
        self.send(mav.MAVLink_manual_control_message(1, x, y, z, r, 0))

    def heartbeat(self):
        self.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))

    def run(self, duration_s, sticks_hz=0.0, heartbeat=True):
        """Step for ``duration_s``; GCS heartbeat at 1 Hz, neutral sticks at ``sticks_hz``."""
        end = self.t + duration_s
        next_hb = next_st = self.t
        while self.t < end - 1e-9:
            self.t += DT_S
            if heartbeat and self.t >= next_hb:
                self.heartbeat()
                next_hb += 1.0
            if sticks_hz and self.t >= next_st:
                self.sticks()
                next_st += 1.0 / sticks_hz
            self.ap.step(self.t, DT_S)

    def status(self):
        return self.ap.telemetry.build(self.ap, 0, self.t).system_status

    def sys_status(self):
        m = self.ap.telemetry.build(self.ap, 1, self.t)
        return (
            m.onboard_control_sensors_present,
            m.onboard_control_sensors_enabled,
            m.onboard_control_sensors_health,
            m.voltage_battery,
        )

    def texts(self):
        return list(self.ap.telemetry.texts)

    def event_times(self, fragment):
        return [t for t, text in self.ap.events if fragment in text]

    def command(self, command, *params):
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.send(mav.MAVLink_command_long_message(1, 1, command, 0, *p))

    def arm(self):
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def mode(self, mode):
        self.command(mav.MAV_CMD_DO_SET_MODE, 1, int(mode))


def test_nobody_sent_sticks_raises_pilot_input_failsafe_timeout_after_boot_disarmed():
    s = Sim()
    s.run(2.9)
    assert s.status() == mav.MAV_STATE_STANDBY and not s.ap.failsafe_pilot
    s.run(0.2)
    (t_raised,) = s.event_times("Lost manual control")
    print(f"pilot-input failsafe raised {t_raised - BOOT_S:.2f} s after boot, disarmed")
    assert t_raised - BOOT_S == pytest.approx(3.0, abs=DT_S + 1e-9)
    assert s.status() == mav.MAV_STATE_CRITICAL and not s.ap.armed
    assert (mav.MAV_SEVERITY_CRITICAL, "Lost manual control") in s.texts()
    s.sticks()
    s.run(DT_S)
    assert s.status() == mav.MAV_STATE_STANDBY and not s.ap.failsafe_pilot
    assert s.event_times("Lost manual control") == [t_raised]  # no text on clearing
    s.run(3.1)  # sticks stop: raised again, and said again
    assert s.status() == mav.MAV_STATE_CRITICAL and len(s.event_times("Lost manual")) == 2


@pytest.mark.parametrize("mode", [SubMode.GUIDED, SubMode.ALT_HOLD, SubMode.MANUAL])
def test_armed_vehicle_disarms_when_sticks_stop_in_every_mode(mode):
    s = Sim()
    s.run(1.0, sticks_hz=10.0)
    s.mode(mode)
    s.arm()
    s.run(2.0, sticks_hz=10.0)
    assert s.ap.armed and s.status() == mav.MAV_STATE_ACTIVE
    last = s.ap.last_pilot_input_s
    s.run(3.5)  # GCS heartbeats go on; setpoints or not, no sticks
    (t_off,) = s.event_times("Disarming motors (pilot input failsafe)")
    print(f"{mode.name}: disarmed {t_off - last:.2f} s after the last MANUAL_CONTROL")
    assert t_off - last == pytest.approx(3.0, abs=DT_S + 1e-9)
    assert not s.ap.armed and s.status() == mav.MAV_STATE_CRITICAL


def test_arming_while_raised_does_not_act_again_as_ardusub():
    # ArduSub acts once, when the failsafe is raised: arming later (no sticks) stays armed,
    # CRITICAL, until sticks arrive and stop again.
    s = Sim()
    s.run(3.5)
    assert s.ap.failsafe_pilot
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    s.run(5.0)
    assert s.ap.armed and s.status() == mav.MAV_STATE_CRITICAL
    s.run(1.0, sticks_hz=10.0)
    assert s.status() == mav.MAV_STATE_ACTIVE
    s.run(3.1)
    assert not s.ap.armed


@pytest.mark.parametrize(("action", "armed_after"), [(0, True), (1, True), (2, False)])
def test_fs_pilot_input_off_warn_disarm(action, armed_after):
    s = Sim(fs_pilot_input=action)
    s.run(0.5, sticks_hz=10.0)
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    s.run(4.0)
    assert s.ap.armed is armed_after
    assert s.ap.failsafe_pilot is (action != 0)
    assert len(s.event_times("Lost manual control")) == (0 if action == 0 else 1)


def test_manual_control_counts_as_gcs_heartbeat_and_only_from_the_gcs_sysid():
    s = Sim(fs_gcs_enable=3)
    s.run(1.0, sticks_hz=10.0)
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    s.run(8.0, sticks_hz=10.0, heartbeat=False)  # sticks, no heartbeat: no GCS failsafe
    assert s.ap.armed and s.ap.mode == SubMode.ALT_HOLD and not s.ap.failsafe_gcs
    for _ in range(200):  # another system's sticks keep nothing alive
        s.send(mav.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0), src=(42, 190))
        s.run(DT_S, heartbeat=False)
    assert not s.ap.armed and s.event_times("pilot input failsafe")


def test_sys_status_bits_as_ardusub():
    s = Sim()
    s.run(0.5)
    present, enabled, health, _ = s.sys_status()
    print(f"SYS_STATUS present {present:#x} enabled {enabled:#x} health {health:#x}")
    # no fence: GEOFENCE neither present nor enabled but healthy (MAVProxy: no breach)
    assert health & GEOFENCE and not present & GEOFENCE and not enabled & GEOFENCE
    assert present & enabled & ~health == 0  # nothing failing
    assert not present & RC  # no MANUAL_CONTROL seen yet
    s.sticks()
    s.run(DT_S)
    present, enabled, health, _ = s.sys_status()
    assert present & enabled & health & RC
    hold = mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    assert present & hold and not enabled & hold  # MANUAL: no depth control
    s.mode(SubMode.ALT_HOLD)
    assert s.sys_status()[1] & s.sys_status()[2] & hold


def test_leak_texts_every_20_s_surfaces_when_armed_and_leaves_status():
    s = Sim(fs_leak_enable=2)
    s.run(0.5, sticks_hz=10.0)
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    s.ap.set_fault("leak")
    s.run(41.0, sticks_hz=10.0)
    times = s.event_times("Leak Detected")
    print("Leak Detected at", [round(t - times[0], 2) for t in times], "s")
    assert len(times) == 3 and np.allclose(np.diff(times), 20.0, atol=DT_S + 1e-9)
    assert (mav.MAV_SEVERITY_CRITICAL, "Leak Detected") in s.texts()
    assert s.ap.mode == SubMode.SURFACE and s.ap.armed
    assert s.status() == mav.MAV_STATE_ACTIVE  # ArduSub: a leak is not any_failsafe_triggered
    s.ap.set_fault("leak", False)
    s.run(DT_S, sticks_hz=10.0)
    assert not s.ap.failsafe.leak


def test_ekf_fault_after_2_s_is_critical_unhealthy_and_disarms_with_fs_ekf_action_2():
    s = Sim(fs_ekf_action=2)
    s.run(0.5, sticks_hz=10.0)
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    t0 = s.t
    s.ap.set_fault(Fault.EKF)
    s.run(1.9, sticks_hz=10.0)
    assert s.ap.armed and s.status() == mav.MAV_STATE_ACTIVE
    s.run(0.2, sticks_hz=10.0)
    (t_bad,) = s.event_times("EKF bad")
    assert t_bad - t0 == pytest.approx(2.0, abs=DT_S + 1e-9)
    assert not s.ap.armed and s.status() == mav.MAV_STATE_CRITICAL
    present, enabled, health, _ = s.sys_status()
    assert present & enabled & ~health == AHRS


def test_depth_sensor_fault_drops_depth_modes_to_manual_without_critical():
    s = Sim()
    s.run(0.5, sticks_hz=10.0)
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    s.ap.set_fault("depth_sensor")
    s.run(1.0, sticks_hz=10.0)
    assert s.ap.mode == SubMode.MANUAL and s.ap.armed
    assert len(s.event_times("Depth sensor error!")) == 1
    assert s.status() == mav.MAV_STATE_ACTIVE
    present, enabled, health, _ = s.sys_status()
    assert present & enabled & ~health == DEPTH


def test_battery_failsafe_latches_critical_and_low_voltage():
    s = Sim(batt_fs_low_act=3)
    s.run(0.5, sticks_hz=10.0)
    s.mode(SubMode.ALT_HOLD)
    s.arm()
    s.ap.set_fault(Fault.BATTERY)
    s.run(0.5, sticks_hz=10.0)
    assert s.event_times("Battery 1 is low 13.50V") and s.ap.mode == SubMode.SURFACE
    *_, health, mv = s.sys_status()
    assert not health & BATTERY and mv == 13500
    s.ap.set_fault(Fault.BATTERY, False)  # voltage back, but ArduSub's battery failsafe latches
    s.run(0.5, sticks_hz=10.0)
    assert s.status() == mav.MAV_STATE_CRITICAL and s.sys_status()[3] == 15800


def test_bad_fault_name_is_one_clear_sentence():
    s = Sim()
    with pytest.raises(ValueError, match=r"fault expected one of leak, ekf, .* found 'flood'"):
        s.ap.set_fault("flood")


def test_reboot_resets_failsafes_keeps_faults():
    s = Sim()
    s.ap.set_fault("leak")
    s.run(4.0)
    assert s.ap.failsafe_pilot
    s.ap.reboot(s.t)
    assert not s.ap.failsafe_pilot and s.ap.boot_s == s.t
    s.run(2.9)
    assert not s.ap.failsafe_pilot and s.ap.failsafe.leak
    s.run(0.2)
    assert s.ap.failsafe_pilot


def test_command_log_counts_what_arrived_with_stamps_and_sources():
    s = Sim()
    s.run(0.5, sticks_hz=10.0)  # 5 sticks from (255, 190)
    s.mode(SubMode.MANUAL)  # the link's DO_SET_MODE
    t_pilot = s.t
    s.send(mav.MAVLink_set_mode_message(1, 1, int(SubMode.MANUAL)), src=(255, 1))  # a pilot
    s.run(0.2)
    setpoint = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 0x05C7, 0, 0, 0, 0.3, 0.0, 0.1, 0, 0, 0, 0, 0.2
    )
    s.send(setpoint)  # outside GUIDED: ignored by the vehicle, still counted
    s.send(mav.MAVLink_param_request_read_message(1, 1, b"FS_GCS_ENABLE", -1))
    log = s.ap.commands
    assert log.count("MANUAL_CONTROL", until_s=t_pilot) == 5
    assert log.count(("MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED"), since_s=t_pilot) == 1
    (sp,) = s.ap.received("SET_POSITION_TARGET_LOCAL_NED")
    assert sp.velocity_m_s == pytest.approx((0.3, 0.0, 0.1)) and sp.yaw_rate_rad_s == 0.2
    assert sp.stamp_s == s.t and (sp.src_system, sp.src_component) == (255, 190)
    (pilot,) = s.ap.received("SET_MODE", src_component=1)
    assert pilot.mode == int(SubMode.MANUAL) and pilot.stamp_s == t_pilot
    (cmd,) = s.ap.received("COMMAND_LONG")
    assert cmd.command == mav.MAV_CMD_DO_SET_MODE and cmd.mode == int(SubMode.MANUAL)
    assert s.ap.received("MANUAL_CONTROL")[0].sticks == (0, 0, 500, 0)
    assert len(log) == 8  # the parameter read and heartbeats are not command-bearing
    assert log.count(since_s=math.inf) == 0
    with pytest.raises(ValueError, match=r"kind expected among .* found MANUAL_CONTRL"):
        log.count("MANUAL_CONTRL")

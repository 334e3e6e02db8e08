"""The link in driven mode against the simulated ArduSub over an in-memory pair.

No sockets, no threads, no wall clock: the test's driver steps the autopilot on sim time and
the link pumps after each step, as a single-threaded simulation does. What the autopilot
handles is counted at its end (``SimAutopilot.handle`` wrapped).
"""

import threading

import numpy as np
import pytest

from bridge.mavlink import ardusub, tlog
from bridge.mavlink.ardusub import ArduSubLink
from bridge.mavlink.config import MavlinkConfig
from bridge.mavlink.link import CommandPath, LinkError
from bridge.mavlink.memory import memory_pair
from fishaware.frames import Frame
from fishaware.types import VelocityCommand
from sim_tests.autopilot import SimAutopilot, SimAutopilotConfig
from sim_tests.autopilot.modes import SubMode
from sim_tests.vehicle import SimVehicle, VehicleDynamicsConfig

CONTROL = ("MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED")


class Rig:
    """A SimAutopilot and a driven ArduSubLink on one sim clock (steps of ``dt_s``)."""

    def __init__(self, position=True, dt_s=0.02, tlog_path=None, ap_cfg=None, link_cfg=None):
        a, b = memory_pair()
        vehicle = SimVehicle(VehicleDynamicsConfig(), np.array([0.0, 0.0, 5.0]))
        self.ap = SimAutopilot(vehicle, position, ap_cfg or SimAutopilotConfig(), a, boot_s=0.0)
        self.dt_s = dt_s
        self.k = 0
        self.seen = []  # (autopilot time, type, message) of what the GCS sent
        handle = self.ap.handle

        def counting(msg):
            if msg.get_srcSystem() == 255:
                self.seen.append((self.ap.now_s, msg.get_type(), msg))
            handle(msg)

        self.ap.handle = counting
        self.link = ArduSubLink(
            "mem:sim", link_cfg, tlog_path=tlog_path, clock=self.now, driver=self.step,
            connection=b,
        )  # fmt: skip

    def now(self):
        return self.k * self.dt_s

    def step(self):
        self.k += 1
        self.ap.step(self.now(), self.dt_s)

    def run(self, duration_s, each=None):
        """Step, pump, then ``each()`` (the caller's tick), for ``duration_s`` of sim time."""
        for _ in range(round(duration_s / self.dt_s)):
            self.step()
            self.link.pump()
            if each is not None:
                each()

    def kinds_after(self, t_s, kinds=CONTROL):
        return [m for t, k, m in self.seen if t > t_s and k in kinds]

    def count_after(self, t_s, kind):
        return sum(1 for t, k, _ in self.seen if t > t_s and k == kind)


def forward(link):
    return VelocityCommand(link.now(), Frame.BODY_FRD, np.array([0.3, 0.1, 0.0]), 0.1)


class _NoWallClock:
    """Stands in for the ``time`` module: the driven path must not read the wall clock."""

    def __getattr__(self, name):
        raise AssertionError(f"driven link read time.{name}")


@pytest.fixture
def no_wall_clock(monkeypatch):
    monkeypatch.setattr(ardusub, "time", _NoWallClock())
    monkeypatch.setattr(tlog, "time", _NoWallClock())


@pytest.mark.parametrize("position", [True, False], ids=["guided", "alt_hold"])
def test_driven_connect_engage_params_arm_without_threads_or_wall_clock(
    position, no_wall_clock, tmp_path
):
    threads = threading.active_count()
    rig = Rig(position, tlog_path=tmp_path / "link.tlog")
    link, ap = rig.link, rig.ap
    link.connect(3.0)
    assert link.telemetry.mode == "MANUAL" and rig.now() <= 0.1
    rig.run(2.0)  # connected, not engaged: heartbeats only, no keepalive
    assert rig.count_after(0.0, "HEARTBEAT") == 3  # at t 0.02, 1.02 and 2.02 s
    assert rig.kinds_after(0.0) == [] and link.release_reason == "not engaged"
    assert not link.send_velocity(forward(link)) and link.status().not_engaged == 1
    t_engage = rig.now()
    path = link.engage()
    want = "GUIDED" if position else "ALT_HOLD"
    assert path == (CommandPath.GUIDED if position else CommandPath.MANUAL_CONTROL)
    assert link.engaged_mode == want and link.release_reason is None
    assert ap.mode == SubMode[want] and ap.armed
    print(f"engage {want}: {rig.now() - t_engage:.2f} s of sim time")
    assert rig.now() - t_engage <= 2.5  # two 1 Hz heartbeat confirmations
    # neutral keepalive sticks reached the autopilot before the arm command
    during = [(k, m) for t, k, m in rig.seen if t > t_engage]
    first_sticks = next(i for i, (k, _) in enumerate(during) if k == "MANUAL_CONTROL")
    arm = next(i for i, (k, m) in enumerate(during) if k == "COMMAND_LONG" and m.command == 400)
    assert first_sticks < arm and (during[first_sticks][1].z, during[first_sticks][1].x) == (
        500,
        0,
    )
    # keepalive at 10 Hz on sim time while engaged
    t0 = rig.now()
    rig.run(2.0)
    assert rig.count_after(t0, "MANUAL_CONTROL") == 20
    # parameters and version
    assert link.get_param("FS_PILOT_TIMEOUT") == pytest.approx(3.0)
    link.set_param("FS_PILOT_TIMEOUT", 1.0)
    assert ap.params.get("FS_PILOT_TIMEOUT") == 1.0
    assert link.get_param("NO_SUCH_PARAM", timeout_s=0.4) is None
    assert link.request_autopilot_version() is not None
    # commands flow in the engaged mode and move the vehicle
    p0 = ap.vehicle.position_m.copy()
    rig.run(2.0, lambda: link.send_velocity(forward(link)))
    moved = ap.vehicle.position_m - p0
    print(f"{want}: 0.3 m/s forward for 2 s moved {moved.round(3)} m")
    assert moved[0] > 0.2
    link.disarm()
    assert not ap.armed and not link.telemetry.armed
    assert link.release_reason == f"vehicle disarmed (engaged {want})"
    link.close()
    assert threading.active_count() == threads


def _scripted_run(tlog_path, key=None):
    rig = Rig(True, tlog_path=tlog_path)
    if key is not None:  # fixed initial timestamps and link ids: signed bytes reproduce too
        rig.ap.connection.setup_signing(key, initial_timestamp=1_000_000, link_id=1)
        rig.link._given_conn.setup_signing(key, initial_timestamp=1_000_000, link_id=2)
    link = rig.link
    link.connect(3.0)
    rig.run(1.0)
    link.set_param("FS_GCS_TIMEOUT", 2.0)
    link.engage()
    rig.run(3.0, lambda: link.send_velocity(forward(link)))
    link.disengage()
    rig.run(1.0)
    link.close()
    return rig


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_same_script_twice_gives_byte_identical_tlogs(tmp_path, signed):
    threads = threading.active_count()
    key = bytes(range(32)) if signed else None
    first = _scripted_run(tmp_path / "a.tlog", key)
    second = _scripted_run(tmp_path / "b.tlog", key)
    a, b = (tmp_path / "a.tlog").read_bytes(), (tmp_path / "b.tlog").read_bytes()
    print(f"tlog {len(a)} B, {first.link._tlog.count} records, sim time {first.now():.2f} s")
    assert len(a) > 10_000 and a == b
    assert first.ap.vehicle.position_m.tolist() == second.ap.vehicle.position_m.tolist()
    assert first.ap.counters["bad_data"] == 0 and first.link.status().bad_packets == 0
    assert first.link.release_reason == "disengaged" and not first.ap.armed
    assert threading.active_count() == threads


def _takeover(rig, how):
    if how == "pilot_mode":  # as sim_tests/closed_loop.py's _faults does
        rig.ap.mode = SubMode.MANUAL
    else:
        rig.ap.armed = False


@pytest.mark.parametrize("how", ["pilot_mode", "pilot_disarm"])
@pytest.mark.parametrize("position", [True, False], ids=["guided", "alt_hold"])
def test_after_a_takeover_nothing_but_heartbeats_reaches_the_autopilot(position, how):
    rig = Rig(position)
    link = rig.link
    link.connect(3.0)
    link.engage()
    # a caller that keeps commanding whatever happens (the old ROS bridge node)
    tick = lambda: link.send_velocity(forward(link))  # noqa: E731
    rig.run(1.5, tick)
    t_switch = rig.now()
    _takeover(rig, how)
    t_release = None
    for _ in range(round(1.5 / rig.dt_s)):  # the next 1 Hz heartbeat tells the link
        rig.step()
        rig.link.pump()
        if t_release is None and link.released:
            t_release = rig.now()
        tick()
    assert t_release is not None and t_release - t_switch <= 1.0 + rig.dt_s
    window = rig.kinds_after(t_switch)
    rig.run(5.0, tick)
    after = rig.kinds_after(t_release)
    heartbeats = rig.count_after(t_release, "HEARTBEAT")
    print(
        f"{how} ({link.engaged_mode}): released {t_release - t_switch:.2f} s after the "
        f"takeover ({link.release_reason}); {len(window) - len(after)} control messages in "
        f"that window, {len(after)} after, {heartbeats} heartbeats after"
    )
    assert after == [] and heartbeats >= 5
    assert not link.send_velocity(forward(link)) and not link.stop()
    assert link.command_path() == CommandPath.NONE
    assert link.status().release_reason == link.release_reason is not None
    # a new engage takes the vehicle back
    t_back = rig.now()
    assert link.engage() != CommandPath.NONE and link.release_reason is None
    rig.run(0.5, tick)
    assert rig.kinds_after(t_back) != []


@pytest.mark.parametrize("position", [True, False], ids=["guided", "alt_hold"])
def test_disengage_one_zero_command_then_heartbeats_then_disarmed(position):
    rig = Rig(position)
    link = rig.link
    link.connect(3.0)
    link.engage()
    tick = lambda: link.send_velocity(forward(link))  # noqa: E731
    rig.run(1.0, tick)
    rig.step()  # deliver what is in flight
    mark = len(rig.seen)
    assert link.disengage()
    assert not rig.ap.armed and not link.telemetry.armed
    assert link.release_reason == "disengaged" and link.engaged_mode is not None
    rig.run(3.0, tick)
    sent = [(k, m) for _, k, m in rig.seen[mark:] if k in CONTROL]
    assert len(sent) == 1
    kind, zero = sent[0]
    if position:
        assert kind == "SET_POSITION_TARGET_LOCAL_NED"
        assert (zero.vx, zero.vy, zero.vz, zero.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    else:
        assert kind == "MANUAL_CONTROL" and (zero.x, zero.y, zero.z, zero.r) == (0, 0, 500, 0)
    disarms = [m for _, k, m in rig.seen[mark:] if k == "COMMAND_LONG" and m.command == 400]
    assert disarms and disarms[0].param1 == 0.0
    assert sum(1 for _, k, _ in rig.seen[mark:] if k == "HEARTBEAT") >= 3


def test_disengage_can_leave_the_vehicle_armed():
    rig = Rig(True)
    link = rig.link
    link.connect(3.0)
    link.engage()
    rig.run(0.5)
    assert link.disengage(disarm=False)
    rig.run(4.0)  # > FS_PILOT_TIMEOUT: no keepalive now, so the pilot-input failsafe disarms
    assert not rig.ap.armed and rig.ap.failsafe_pilot
    assert any("pilot input failsafe" in text for _, text in rig.ap.events)


def test_engaged_keepalive_holds_against_the_pilot_input_failsafe():
    rig = Rig(False, ap_cfg=SimAutopilotConfig())
    link = rig.link
    link.connect(3.0)
    link.set_param("FS_PILOT_TIMEOUT", 0.5)
    link.engage()
    rig.run(3.0)  # no velocity commands: the neutral keepalive alone
    assert rig.ap.armed and not rig.ap.failsafe_pilot and link.release_reason is None


def test_failed_engage_leaves_the_link_released():
    rig = Rig(False, link_cfg=MavlinkConfig(path="guided"))  # GUIDED refused: no position
    link = rig.link
    link.connect(3.0)
    with pytest.raises(LinkError, match="mode GUIDED to be ACCEPTED, found FAILED"):
        link.engage()
    assert link.released and link.release_reason.startswith("engage failed: ")
    rig.step()  # deliver the keepalive the engage had in flight
    t0 = rig.now()
    rig.run(1.0)
    assert rig.kinds_after(t0) == []


def test_a_companion_heartbeat_neither_changes_the_mode_nor_releases():
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    rig = Rig(True)
    link = rig.link
    link.connect(3.0)
    link.engage()
    camera = mavlink2.MAVLink(None, srcSystem=1, srcComponent=100)
    packet = camera.heartbeat_encode(30, 8, 0, 0, 4).pack(camera)  # MAV_TYPE_CAMERA, STABILIZE
    rig.ap.connection.write(packet)
    rig.run(0.5)
    assert link.telemetry.mode == "GUIDED" and link.release_reason is None


def test_driver_that_leaves_the_clock_standing_is_an_error():
    _, b = memory_pair()
    link = ArduSubLink("mem:sim", clock=lambda: 0.0, driver=lambda: None, connection=b)
    with pytest.raises(LinkError, match="expected the driver to advance the link's clock"):
        link.connect(1.0)


def test_pump_refuses_a_threaded_link():
    _, b = memory_pair()
    link = ArduSubLink("mem:sim", connection=b)
    with pytest.raises(RuntimeError, match=r"pump\(\) drives a link made with a driver"):
        link.pump()


def test_connect_times_out_on_sim_time():
    _, b = memory_pair()
    t = [0.0]

    def driver():
        t[0] += 0.1

    link = ArduSubLink("mem:sim", clock=lambda: t[0], driver=driver, connection=b)
    with pytest.raises(LinkError, match="expected a HEARTBEAT from system 1 within 2 s"):
        link.connect(2.0)
    assert t[0] == pytest.approx(2.0)

"""The runtime against an in-memory vehicle and a synthetic fish source (no sockets)."""

import numpy as np

from bridge.mavlink.link import CommandPath
from bridge.runtime import Runtime
from control import RuntimeConfig, RuntimeMode
from estimation import FishTracker
from fishaware.frames import Frame
from fishaware.mission import MissionConfig
from fishaware.rig import StereoRigConfig, VehicleBodyConfig
from fishaware.types import FishObservations, VehicleState, VelocityCommand
from planner.config import PlannerConfig
from planner.mpc import Planner
from sim_tests.vehicle import SimVehicle, VehicleDynamicsConfig


class MemoryLink:
    """A VehicleLink over a SimVehicle, stepped by the test (GUIDED velocity semantics)."""

    url = "memory://"

    def __init__(self, position_valid=True):
        self.vehicle = SimVehicle(VehicleDynamicsConfig(), [0.0, 0.0, 5.0], 0.0)
        self.now = 0.0
        self.cmd = VelocityCommand.stop(0.0)
        self.armed = False
        self.mode = "MANUAL"
        self.position_valid = position_valid
        self.heard = True
        self.sent = 0
        self.stops = 0

    def engage(self, timeout_s=None):
        self.armed, self.mode = True, "GUIDED" if self.position_valid else "ALT_HOLD"
        return CommandPath.GUIDED if self.position_valid else CommandPath.MANUAL_CONTROL

    def send_velocity(self, cmd):
        if not self.heard:
            return False
        self.cmd = cmd
        self.sent += 1
        return True

    def stop(self):
        self.stops += 1
        self.cmd = VelocityCommand.stop(self.now)
        return self.heard

    def disengage(self, disarm=True, timeout_s=None, force=False):
        self.stops += 1
        self.cmd = VelocityCommand.stop(self.now)
        self.armed = self.armed and not disarm
        return self.heard

    def advance(self, dt):
        body = self.cmd.in_body(self.vehicle.yaw_rad).velocity_m_s
        self.vehicle.step(dt, body, self.cmd.yaw_rate_rad_s)
        self.now += dt

    def latest_state(self, max_age_s):
        v = self.vehicle
        t = self.now
        hb = t if self.heard else t - 5.0
        return VehicleState(
            t,
            v.pose(),
            v.world_velocity_m_s,
            v.yaw_rate_rad_s,
            self.armed,
            self.mode,
            self.position_valid,
            attitude_stamp_s=t,
            position_stamp_s=t,
            depth_stamp_s=t,
            heartbeat_stamp_s=hb,
        )


class StaticFishSource:
    """Perfect observations of fixed fish (world NED) from the vehicle's true pose."""

    def __init__(self, link, rig, fish_world_m, period_s=0.04):
        self.link, self.rig, self.fish = link, rig, np.asarray(fish_world_m, float)
        self.period_s = period_s
        self.next_s = 0.0
        self.blackout = (np.inf, np.inf)

    def poll(self, now_s):
        out = []
        while self.next_s <= now_s:
            t = self.next_s
            self.next_s += self.period_s
            if self.blackout[0] <= t < self.blackout[1]:
                continue
            T_world_cam = self.link.vehicle.pose() @ self.rig.T_body_cam()
            p = T_world_cam.inverse().apply(self.fish)
            vis = p[:, 2] > 0.3
            n = int(vis.sum())
            out.append(
                FishObservations(
                    t,
                    Frame.CAM_LEFT_OPTICAL,
                    p[vis],
                    np.tile(np.eye(3) * 1e-4, (n, 1, 1)),
                    np.flatnonzero(vis),
                    np.full(n, 0.44),
                    np.full(n, 0.02),
                )
            )
        return out


def make(fish, position_valid=True, mission=None):
    rig = StereoRigConfig()
    link = MemoryLink(position_valid)
    src = StaticFishSource(link, rig, fish)
    mission = mission or MissionConfig(
        kind="waypoints", waypoints_m=((12.0, 0.0, 5.0),), speed_m_s=0.4
    )
    rt = Runtime(
        RuntimeConfig(),
        link,
        src,
        FishTracker(T_body_cam=rig.T_body_cam()),
        Planner(PlannerConfig(), VehicleBodyConfig()),
        mission,
        rig,
    )
    return rt, link, src


def fly(rt, link, seconds, dt=0.1):
    reports = []
    for _ in range(round(seconds / dt)):
        link.advance(dt)
        reports.append(rt.step(link.now))
    return reports


def test_runtime_flies_mission_and_keeps_standoff_from_a_fish_on_the_path():
    fish = [[6.0, 0.3, 5.0]]
    rt, link, _ = make(fish)
    assert rt.engage() == CommandPath.GUIDED
    reports, pos_hist = [], []
    for _ in range(450):
        link.advance(0.1)
        reports.append(rt.step(link.now))
        pos_hist.append(link.vehicle.position_m.copy())
    d = np.linalg.norm(np.array(pos_hist) - np.array(fish[0]), axis=1)
    clearance_bl = (d.min() - VehicleBodyConfig().hull_radius_m) / 0.44
    print(f"min clearance {clearance_bl:.2f} BL, final progress {reports[-1].progress:.3f}")
    assert clearance_bl >= 1.0  # the hard minimum is never crossed
    assert clearance_bl >= 2.5  # close to the 3.8 BL soft standoff despite the lagging vehicle
    assert reports[-1].progress > 0.95
    assert rt.counters.commands_sent > 400
    assert link.vehicle.position_m[0] > 11.5
    modes = {r.mode for r in reports}
    assert RuntimeMode.PILOT_OVERRIDE not in modes and RuntimeMode.LINK_LOST not in modes


def test_camera_blackout_slows_to_a_stop_then_recovers():
    rt, link, src = make([[30.0, 5.0, 5.0]])
    rt.engage()
    fly(rt, link, 5.0)
    src.blackout = (link.now, link.now + 4.0)
    reports = fly(rt, link, 4.0)
    assert reports[-1].mode == RuntimeMode.NO_PERCEPTION
    speed_end = np.linalg.norm(link.vehicle.world_velocity_m_s)
    assert speed_end < 0.05, speed_end
    assert np.linalg.norm(reports[-1].sent.velocity_m_s) == 0.0
    after = fly(rt, link, 2.0)
    assert after[-1].mode == RuntimeMode.ACTIVE


def test_pilot_takeover_stops_commanding():
    rt, link, _ = make([[30.0, 5.0, 5.0]])
    rt.engage()
    fly(rt, link, 3.0)
    n_before = link.sent
    link.mode = "MANUAL"
    reports = fly(rt, link, 3.0)
    assert all(r.mode == RuntimeMode.PILOT_OVERRIDE and r.sent is None for r in reports[1:])
    assert link.sent == n_before


def test_link_loss_withholds_commands_and_recovers():
    rt, link, _ = make([[30.0, 5.0, 5.0]])
    rt.engage()
    fly(rt, link, 3.0)
    link.heard = False
    lost = fly(rt, link, 2.0)
    assert all(r.sent is None for r in lost) and lost[-1].mode == RuntimeMode.LINK_LOST
    link.heard = True
    back = fly(rt, link, 1.0)
    assert back[-1].mode == RuntimeMode.ACTIVE and back[-1].sent is not None


def test_dead_reckoning_without_position_estimate_still_avoids_fish():
    fish = [[6.0, 0.3, 5.0]]
    rt, link, _ = make(fish, position_valid=False)
    assert rt.engage() == CommandPath.MANUAL_CONTROL
    path = []
    for _ in range(500):
        link.advance(0.1)
        rt.step(link.now)
        path.append(link.vehicle.position_m.copy())
    d = np.linalg.norm(np.array(path) - np.array(fish[0]), axis=1)
    clearance_bl = (d.min() - VehicleBodyConfig().hull_radius_m) / 0.44
    north = link.vehicle.position_m[0]
    print(f"dead reckoning: min clearance {clearance_bl:.2f} BL, flew {north:.2f} m north")
    assert clearance_bl >= 1.0
    # it flies the mission on its own setpoints (a planner that refused the dead-reckoned
    # estimate held the vehicle at the start, and this test passed on a vehicle that never moved)
    assert north > 8.0


def _drift_run(observe: bool, current=(0.06, -0.04, 0.0), seconds=40.0):
    """A SimVehicle in a current, sent zero-velocity yield setpoints at 10 Hz for ``seconds``;
    with ``observe`` they go through the DriftObserver. Its path and the final estimate."""
    from control.velocity_loop import DriftObserver, VelocityLoopConfig

    link = MemoryLink()
    obs = DriftObserver(VelocityLoopConfig())
    sent = None
    path = []
    for _ in range(int(seconds * 10)):
        state = link.latest_state(np.inf)
        obs.update(link.now, state, sent)
        cmd = VelocityCommand(link.now, Frame.WORLD_NED, np.zeros(3), 0.0, "yield")
        sent = obs.setpoint(cmd) if observe else cmd
        link.cmd = sent
        for _step in range(5):
            link.vehicle.step(0.02, sent.in_body(link.vehicle.yaw_rad).velocity_m_s, 0.0, current)
        link.now += 0.1
        path.append(link.vehicle.position_m.copy())
    return np.array(path), obs.drift_m_s


def test_drift_observer_holds_a_yielding_vehicle_against_the_current():
    # the sim's loop differs from the runtime's model (sway lags 0.9 s, gain 0.8 vs 0.85)
    path, drift = _drift_run(observe=True)
    np.testing.assert_allclose(drift, [0.06, -0.04, 0.0], atol=0.01)
    moved_last_20_s = float(np.linalg.norm(path[-1] - path[-200]))
    assert moved_last_20_s < 0.1  # < 5 mm/s over ground once the estimate has settled
    plain, _ = _drift_run(observe=False)
    drifted = float(np.linalg.norm(plain[-1] - plain[-200]))
    assert drifted > 1.3  # a plain zero setpoint drifts with the 0.072 m/s current
    print(f"last 20 s: moved {moved_last_20_s:.3f} m with the estimate, {drifted:.2f} m without")


def test_drift_observer_holds_without_a_position_and_caps_the_estimate():
    from control.velocity_loop import DriftObserver, VelocityLoopConfig

    obs = DriftObserver(VelocityLoopConfig(max_drift_m_s=0.1))
    link = MemoryLink()
    link.vehicle.step(0.02, np.zeros(3), 0.0, np.array([1.0, 0.0, 0.0]))
    zero = VelocityCommand(0.0, Frame.WORLD_NED, np.zeros(3), 0.0, "yield")
    for k in range(50):
        link.now = 0.1 * k
        obs.update(link.now, link.latest_state(np.inf), zero)
    assert np.isclose(np.linalg.norm(obs.drift_m_s), 0.1)  # a 1 m/s "current" is capped
    held = obs.drift_m_s.copy()
    link.position_valid = False
    for k in range(50, 60):
        link.now = 0.1 * k
        obs.update(link.now, link.latest_state(np.inf), zero)
    np.testing.assert_array_equal(obs.drift_m_s, held)


def test_drift_observer_primes_while_disarmed_and_holds_when_armed_without_our_setpoint():
    from control.velocity_loop import DriftObserver, VelocityLoopConfig

    obs = DriftObserver(VelocityLoopConfig())
    link = MemoryLink()  # disarmed: thrusters off, the vehicle moves with the current only
    current = np.array([0.05, 0.02, 0.0])
    for _ in range(150):
        obs.update(link.now, link.latest_state(np.inf), None)
        for _step in range(5):
            link.vehicle.step(0.02, np.zeros(3), 0.0, current)
        link.now += 0.1
    np.testing.assert_allclose(obs.drift_m_s, current, atol=0.003)
    primed = obs.drift_m_s.copy()
    link.armed = True  # armed, but no setpoint of ours: the input is unknown, nothing learnt
    link.vehicle.step(0.02, np.zeros(3), 0.0, -current)
    for _ in range(20):
        link.now += 0.1
        obs.update(link.now, link.latest_state(np.inf), None)
    np.testing.assert_array_equal(obs.drift_m_s, primed)

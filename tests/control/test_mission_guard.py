"""A vehicle must not wander off, whatever the camera shows (issue 19 item 1).

The controller is stepped tick by tick against a kinematic vehicle that moves at the commanded
velocity, with the fish of a recording: they keep their camera-frame positions whatever the
vehicle does, so to the tracker they follow it (yielding and backing away never end). Checked:
the excursion bound, the stall (warn / hold), and the fallback-rate warning.
"""

import numpy as np
import pytest

from control import CommandKind, ControlInputs, Controller, RuntimeConfig, RuntimeMode
from control.progress import FallbackRate, StallMonitor
from control.velocity_loop import loop_gain, loop_setpoint, loop_tau_s
from estimation import FishTracker
from fishaware.frames import Frame
from fishaware.mission import MissionConfig
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig, VehicleBodyConfig
from fishaware.types import FishObservations, VehicleState
from planner.config import PlannerConfig
from planner.mpc import Planner

RIG = StereoRigConfig()
START = np.array([0.0, 0.0, 5.0])
HOLD = MissionConfig(kind="hold")
AHEAD = MissionConfig(kind="waypoints", waypoints_m=((12.0, 0.0, 5.0),), speed_m_s=0.4)
#: A school in the camera frame (x right, y down, z forward), 0.6-1.2 m ahead: inside the hard
#: minimum of most of them, and ten inside their standoff (the planner yields).
SCHOOL = tuple((0.25 * (i % 5 - 2), 0.2 * (i // 5 - 0.5), 0.6 + 0.06 * i) for i in range(10))
ONE_CLOSE = ((0.0, 0.0, 0.7),)
LOOP = RuntimeConfig().velocity_loop


def controller(mission=HOLD, planner=None, **cfg):
    return Controller(
        RuntimeConfig(**cfg),
        FishTracker(T_body_cam=RIG.T_body_cam()),
        planner or Planner(PlannerConfig(time_budget_s=0.0), VehicleBodyConfig()),
        mission,
        RIG.T_body_cam(),
    )


def telemetry(t, p, v, mode="GUIDED"):
    pose = Pose(np.eye(3), np.asarray(p, float), Frame.WORLD_NED, Frame.BODY_FRD)
    return VehicleState(t, pose, np.asarray(v, float), 0.0, True, mode, True, t, t, t, t)


def frame(t, fish_cam):
    p = np.asarray(fish_cam, float).reshape(-1, 3)
    n = len(p)
    return FishObservations(
        t, Frame.CAM_LEFT_OPTICAL, p, np.tile(np.eye(3) * 1e-4, (n, 1, 1)), np.arange(n),
        np.full(n, 0.44), np.full(n, 0.02),
    )  # fmt: skip


def fly(c, seconds, fish_cam, dt=0.1, lost=None, p0=START):
    """Step ``c`` for ``seconds``: (decision, position after it, drift estimate it used).

    The vehicle is the velocity loop the controller models (``v + tau dv/dt = gain u`` per
    axis, no current), so its drift estimate stays near zero.
    ``lost``: (t0, t1), a stretch in which the autopilot is not heard (link lost).
    """
    p, v = np.array(p0, float), np.zeros(3)
    heard = 0.0
    out = []
    for k in range(round(seconds / dt)):
        t = k * dt
        if lost is None or not (lost[0] <= t < lost[1]):
            heard = t
        d = c.step(ControlInputs(t, telemetry(heard, p, v), [frame(t - 0.02, fish_cam)]))
        u = np.zeros(3) if d.command is None else d.command.velocity_m_s
        loop = c.cfg.velocity_loop
        v = v + (1.0 - np.exp(-dt / loop_tau_s(loop))) * (loop_gain(loop) * u - v)
        p = p + dt * v
        out.append((d, p.copy(), c.drift.drift_m_s.copy()))
    return out


def _engaged(**kw):
    c = controller(**kw)
    c.engage("GUIDED")
    return c


# ------------------------------------------------------------------------------ excursion
@pytest.mark.parametrize("fish", [SCHOOL, ONE_CLOSE], ids=["school", "one_close_fish"])
def test_following_fish_push_the_vehicle_no_farther_than_max_excursion(fish):
    free = fly(_engaged(max_excursion_m=0.0, stall_timeout_s=0.0), 60.0, fish)
    bounded = fly(_engaged(max_excursion_m=1.0, stall_timeout_s=0.0), 60.0, fish)
    gone_free = max(float(np.linalg.norm(p - START)) for _, p, _ in free)
    gone = max(float(np.linalg.norm(p - START)) for _, p, _ in bounded)
    kinds = {d.kind for d, *_ in free}
    print(
        f"kinds {sorted(k.value for k in kinds)}; unbounded {gone_free:.2f} m, bounded {gone:.2f} m"
    )
    assert gone_free > 1.5  # the fish do push it (the bound is what stops it)
    # past the bound the vehicle coasts to a stop: at most its top speed x the loop's tau
    coast_m = PlannerConfig().max_speed_horizontal_m_s * LOOP.tau_horizontal_s
    assert gone <= 1.0 + coast_m
    held = [(d, drift) for d, _, drift in bounded if "max_excursion_m bound" in d.reason]
    assert held and all(d.kind == CommandKind.HOLD for d, _ in held)
    for d, drift in held:  # zero over ground: the setpoint cancels the estimated drift
        np.testing.assert_allclose(d.command.velocity_m_s, loop_setpoint(-drift, LOOP))
    assert bounded[-1][0].excursion_m == pytest.approx(gone, abs=0.05)


def test_a_command_back_toward_the_reference_passes_the_bound():
    station = MissionConfig(kind="station_keeping", station_m=tuple(START))
    c = _engaged(mission=station, max_excursion_m=1.0, stall_timeout_s=0.0)
    out = fly(c, 8.0, (), p0=START + np.array([-2.0, 0.0, 0.0]))  # 2 m out, no fish
    d0 = out[0][0]
    assert d0.excursion_m == pytest.approx(2.0, abs=1e-6)
    assert all("bound" not in d.reason for d, *_ in out)
    assert float(np.linalg.norm(out[-1][1] - START)) < 1.0  # it came back


def test_net_keep_out_holds_a_command_outward():
    # a 6 m pen centred 5.5 m south: the start is past the keep-out (6 - 0.5 - hull radius);
    # the planner's own soft keep-out made cheap, so its plan heads out for the waypoint
    cfg = PlannerConfig(
        time_budget_s=0.0, pen_centre_m=(-5.5, 0.0), pen_radius_m=6.0,
        slack_linear_weight=0.0, slack_quadratic_weight=1e-3,
    )  # fmt: skip
    c = controller(AHEAD, Planner(cfg, VehicleBodyConfig()), stall_timeout_s=0.0)
    c.engage("GUIDED")
    out = fly(c, 3.0, ())
    held = [d for d, *_ in out if "net keep-out" in d.reason]
    assert held and all(d.kind == CommandKind.HOLD for d in held)
    assert max(p[0] for _, p, _ in out) < 0.06  # never went farther north (out of the pen)


# ---------------------------------------------------------------------------------- stall
def test_stall_is_declared_with_when_and_why_and_holds():
    c = _engaged(mission=AHEAD, stall_timeout_s=8.0, on_stall="hold")
    out = fly(c, 20.0, SCHOOL, lost=(14.0, 15.5))  # a link loss while holding
    stalled = [d for d, *_ in out if d.stalled is not None]
    assert stalled, [d.reason for d, *_ in out[::20]]
    s = stalled[0].stalled
    print(s)
    assert s.at_s - s.since_s == pytest.approx(8.0, abs=0.11)
    assert s.progress < 0.05 and "yield" in s.reason and "in 8 s" in s.reason
    after = [
        (d, drift)
        for d, _, drift in out
        if d.now_s > s.at_s + 0.05 and d.send and d.kind != CommandKind.STOP
    ]  # what it sent: holds, bar the one stop of the telemetry watchdog at the loss
    assert any(d.mode == RuntimeMode.LINK_LOST for d, *_ in out)
    assert after[-1][0].now_s > 19.0 and after[-1][0].stalled is s  # the pause did not clear it
    assert after and all(d.kind == CommandKind.HOLD for d, _ in after)
    assert all("holding for the pilot" in d.reason for d, _ in after)
    for d, drift in after:
        np.testing.assert_allclose(d.command.velocity_m_s, loop_setpoint(-drift, LOOP))
    assert c.stall_monitor.stalls == [s]


def test_stall_warns_only_when_configured_so():
    c = _engaged(mission=AHEAD, stall_timeout_s=8.0, on_stall="warn")
    out = fly(c, 20.0, SCHOOL)
    s = next(d.stalled for d, *_ in out if d.stalled is not None)
    after = [d for d, *_ in out if d.now_s > s.at_s + 0.05]
    assert not any("holding for the pilot" in d.reason for d in after)
    assert any(d.kind == CommandKind.YIELD for d in after)  # still flying as before


def test_a_link_loss_restarts_the_stall_window_and_a_free_path_never_stalls():
    c = _engaged(mission=AHEAD, stall_timeout_s=8.0)
    out = fly(c, 14.0, SCHOOL, lost=(5.0, 7.0))
    assert any(d.mode == RuntimeMode.LINK_LOST for d, *_ in out)
    assert all(d.stalled is None for d, *_ in out)  # 5 s + 7 s, never 8 s in a row
    free = fly(_engaged(mission=AHEAD, stall_timeout_s=8.0), 20.0, ())
    assert all(d.stalled is None for d, *_ in free) and free[-1][0].progress > 0.3


def test_stall_monitor_numbers():
    m = StallMonitor(timeout_s=10.0, min_progress=0.01)
    kinds = [CommandKind.YIELD] * 3 + [CommandKind.BACK_AWAY]
    stall = None
    for k in range(200):
        t = 0.1 * k
        # 2 % more every whole second: never 10 s without 1 %
        stall = m.update(t, 0.02 * (k // 10), True, kinds[k % 4], 2.5)
        assert stall is None
    for k in range(200, 400):
        t = 0.1 * k
        stall = m.update(t, 0.38, True, kinds[k % 4], 2.5) or stall
    assert stall is not None and stall.since_s == pytest.approx(19.0)
    assert stall.at_s == pytest.approx(29.0) and "yield 75 %, back_away 25 %" in stall.reason
    assert (
        stall.progress == 0.38
        and "in 10 s (progress 38.0 %, 2.5 m off its mission)" in stall.reason
    )
    assert m.update(30.0, 0.38, False, CommandKind.NONE) is stall  # a pause does not clear it
    assert m.update(30.1, 0.38, True, CommandKind.HOLD) is stall
    assert m.update(40.0, 0.4, True, CommandKind.PLAN) is None  # progress again: cleared


# --------------------------------------------------------------------------- fallback rate
def test_fallback_rate_numbers():
    r = FallbackRate(warn_fraction=0.2, window_s=5.0)
    fractions = [r.update(0.1 * k, "over_budget" if k % 10 < 3 else None) for k in range(100)]
    assert fractions[-1] == pytest.approx(0.3, abs=0.021)
    assert r.warning is not None and r.warning.start_s == pytest.approx(5.0)
    assert r.warning.max_fraction == pytest.approx(0.3, abs=0.021)
    assert set(r.warning.statuses) == {"over_budget"}
    assert "planner fell back on 30 % of the ticks in the last 5 s (over_budget 15)" in (
        r.describe()
    )
    for k in range(100, 160):
        r.update(0.1 * k, None)
    assert r.warning is None and r.episodes[0].end_s is not None and r.describe() == ""


def test_controller_warns_when_the_planner_keeps_falling_back():
    starved = Planner(PlannerConfig(time_budget_s=0.0, max_admm_iterations_per_tick=1))
    c = controller(AHEAD, starved, fallback_window_s=2.0, stall_timeout_s=0.0)
    c.engage("GUIDED")
    out = fly(c, 5.0, ((0.0, 0.0, 4.0),))
    warned = [d for d, *_ in out if d.warning]
    assert warned and warned[0].now_s == pytest.approx(2.1, abs=0.11)
    assert warned[-1].fallback_fraction == 1.0 and "over_budget" in warned[-1].warning
    assert c.fallback_rate.episodes[0].statuses == {"over_budget": 20}
    fine = controller(AHEAD, fallback_window_s=2.0, stall_timeout_s=0.0)
    fine.engage("GUIDED")
    assert not any(d.warning for d, *_ in fly(fine, 5.0, ((0.0, 0.0, 4.0),)))

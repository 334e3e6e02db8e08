"""The control core stepped tick by tick with hand-made telemetry: no link, no threads, no clock."""

import dataclasses
import itertools

import numpy as np
import pytest

from control import CommandKind, ControlInputs, Controller, RuntimeConfig, RuntimeMode
from estimation import FishTracker
from fishaware.frames import Frame
from fishaware.mission import MissionConfig
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig, VehicleBodyConfig
from fishaware.types import FishObservations, VehicleState
from planner.config import PlannerConfig
from planner.mpc import Planner

RIG = StereoRigConfig()
MISSION = MissionConfig(kind="waypoints", waypoints_m=((12.0, 0.0, 5.0),), speed_m_s=0.4)


def controller(**cfg):
    return Controller(
        RuntimeConfig(**cfg),
        FishTracker(T_body_cam=RIG.T_body_cam()),
        Planner(PlannerConfig(), VehicleBodyConfig()),
        MISSION,
        RIG.T_body_cam(),
    )


def telemetry(t, north=0.0, armed=True, mode="GUIDED", position=True, heard_s=None, att_s=None):
    heard = t if heard_s is None else heard_s
    att = t if att_s is None else att_s
    pose = Pose(np.eye(3), np.array([north, 0.0, 5.0]), Frame.WORLD_NED, Frame.BODY_FRD)
    return VehicleState(heard, pose, np.zeros(3), 0.0, armed, mode, position, att, att, att, heard)


def frame(t, fish_cam=((0.0, 0.0, 6.0),)):
    p = np.asarray(fish_cam, float)
    n = len(p)
    return FishObservations(
        t, Frame.CAM_LEFT_OPTICAL, p, np.tile(np.eye(3) * 1e-4, (n, 1, 1)), np.arange(n),
        np.full(n, 0.44), np.full(n, 0.02),
    )  # fmt: skip


def run(c, t0, t1, dt=0.1, **tel):
    out = []
    for k in range(round((t1 - t0) / dt)):
        t = t0 + k * dt
        out.append(c.step(ControlInputs(t, telemetry(t, **tel), [frame(t - 0.02)])))
    return out


def test_nothing_is_commanded_before_engage():
    c = controller()
    ds = run(c, 0.0, 1.0)
    assert all(d.kind == CommandKind.NONE and d.command is None for d in ds)
    assert all(d.mode == RuntimeMode.WAITING for d in ds)
    assert c.mission is None  # the mission starts at the first engaged tick


def test_engaged_plans_and_sends_the_lag_compensated_setpoint():
    c = controller()
    run(c, 0.0, 0.5)
    c.engage("GUIDED")
    ds = run(c, 0.5, 3.0)
    assert all(d.kind == CommandKind.PLAN for d in ds[1:]), [d.kind for d in ds]
    d = ds[-1]
    assert d.plan is not None and d.plan.ok
    # u = (v + tau a) / gain: the setpoint leads the plan's first velocity
    lead = np.linalg.norm(d.command.velocity_m_s) - np.linalg.norm(d.plan.velocity_m_s[0])
    assert lead > 0.01
    assert d.command.frame == Frame.WORLD_NED and d.n_tracks == 1


def test_pilot_mode_change_means_nothing_more_ever():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 1.0)
    ds = run(c, 1.0, 2.0, mode="MANUAL") + run(c, 2.0, 3.0)  # back to GUIDED by the pilot
    assert all(d.kind == CommandKind.NONE and d.command is None for d in ds)
    assert all(d.mode == RuntimeMode.PILOT_OVERRIDE for d in ds)
    assert all(d.plan is None for d in ds[1:])  # no planning for a vehicle that is not ours


def test_disarm_by_someone_else_is_an_override():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 1.0)
    ds = run(c, 1.0, 2.0, armed=False)
    assert {d.kind for d in ds} == {CommandKind.NONE} and ds[-1].mode == RuntimeMode.PILOT_OVERRIDE


def test_stale_telemetry_stops_once_then_sends_nothing():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 1.0)
    ds = [
        c.step(ControlInputs(t, telemetry(t, att_s=0.95), [frame(t - 0.02)]))
        for t in np.arange(1.0, 3.0, 0.1)
    ]
    kinds = [d.kind for d in ds]
    assert kinds.count(CommandKind.STOP) == 1
    i = kinds.index(CommandKind.STOP)
    assert ds[i].mode == RuntimeMode.TELEMETRY_STALE and 1.5 <= ds[i].now_s <= 1.55
    assert np.all(ds[i].command.velocity_m_s == 0.0) and ds[i].command.yaw_rate_rad_s == 0.0
    assert all(k == CommandKind.NONE for k in kinds[i + 1 :])


def test_link_lost_sends_nothing_and_resumes():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 1.0)
    lost = [c.step(ControlInputs(t, telemetry(0.95, heard_s=0.95))) for t in np.arange(1, 3, 0.1)]
    assert lost[-1].mode == RuntimeMode.LINK_LOST
    assert all(d.kind == CommandKind.NONE for d in lost[-10:])
    back = run(c, 3.0, 3.5)
    assert back[-1].mode == RuntimeMode.ACTIVE and back[-1].kind == CommandKind.PLAN


def test_stale_perception_ramps_to_a_hold_not_fish_blind_planning():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 3.0)
    ds = [c.step(ControlInputs(t, telemetry(t))) for t in np.arange(3.0, 5.0, 0.1)]
    stale = [d for d in ds if d.mode == RuntimeMode.NO_PERCEPTION]
    assert stale and stale[0].now_s == pytest.approx(4.0, abs=0.11)
    speeds = [float(np.linalg.norm(d.command.velocity_m_s)) for d in stale]
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(speeds))
    assert stale[-1].kind == CommandKind.HOLD and speeds[-1] == 0.0


def test_disengage_ends_commanding():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 1.0)
    c.disengage(1.0)
    ds = run(c, 1.0, 2.0)
    assert all(d.kind == CommandKind.NONE and d.mode == RuntimeMode.WAITING for d in ds)


def test_dead_reckoning_counts_only_delivered_commands():
    def flown(delivered):
        c = controller()
        c.engage("ALT_HOLD")
        d = None
        for k in range(40):
            t = 0.1 * k
            tel = telemetry(t, mode="ALT_HOLD", position=False)
            d = c.step(ControlInputs(t, tel, [frame(t - 0.02)], delivered))
        return d.state.position_m[0]

    assert flown(True) > 0.1  # dead-reckoned north from its own setpoints
    assert flown(False) == 0.0  # nothing went out: nothing to integrate


def test_same_inputs_give_identical_decisions():
    def decisions():
        c = controller()
        c.engage("GUIDED")
        out = []
        for k in range(60):
            t = 0.1 * k
            fish = ((0.3 * np.sin(t), 0.0, 3.0 - 0.02 * k),)
            d = c.step(ControlInputs(t, telemetry(t, north=0.01 * k), [frame(t - 0.02, fish)]))
            out.append((d.kind, None if d.command is None else d.command.velocity_m_s.tobytes()))
        return out

    assert decisions() == decisions()


def test_decision_kinds_follow_the_planner_result_not_its_reason_text():
    c = controller()
    c.engage("GUIDED")
    run(c, 0.0, 1.0)
    # a fish inside the hard minimum right in front: the planner backs away (a fallback kind)
    ds = [
        c.step(ControlInputs(t, telemetry(t), [frame(t - 0.02, ((0.0, 0.0, 0.45),))]))
        for t in np.arange(1.0, 2.0, 0.1)
    ]
    kinds = {d.kind for d in ds[2:]}
    assert kinds <= {CommandKind.BACK_AWAY, CommandKind.HOLD, CommandKind.PLAN}
    assert CommandKind.BACK_AWAY in kinds or CommandKind.PLAN in kinds
    for d in ds:
        if d.plan is not None and d.kind != CommandKind.NONE:
            assert d.plan.kind == d.kind or d.kind == CommandKind.HOLD
    assert dataclasses.is_dataclass(ds[0])

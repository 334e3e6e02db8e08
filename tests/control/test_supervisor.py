import itertools

import numpy as np
import pytest

from control.supervisor import RuntimeMode, Supervisor, WatchdogConfig
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import VehicleState


def state(t, *, armed=True, mode="GUIDED", hb=None, att=None, pos=None, position_valid=True):
    return VehicleState(
        t,
        Pose.identity(Frame.WORLD_NED, Frame.BODY_FRD),
        np.zeros(3),
        0.0,
        armed,
        mode,
        position_valid,
        attitude_stamp_s=t if att is None else att,
        position_stamp_s=t if pos is None else pos,
        depth_stamp_s=t if att is None else att,
        heartbeat_stamp_s=t if hb is None else hb,
    )


@pytest.fixture
def sup():
    s = Supervisor(WatchdogConfig())
    s.engage("GUIDED")
    return s


def test_nominal(sup):
    d = sup.decide(10.0, state(10.0), 9.9, True, False)
    assert d.mode == RuntimeMode.ACTIVE and d.send and d.command_scale == 1.0


def test_link_lost_stops_commanding_and_recovers(sup):
    # heartbeats come at 1 Hz: 1.5 s without one is normal jitter, 3 s is a lost link
    assert sup.decide(10.0, state(10.0, hb=8.5), 9.9, True, False).mode == RuntimeMode.ACTIVE
    d = sup.decide(10.0, state(10.0, hb=7.0), 9.9, True, False)
    assert d.mode == RuntimeMode.LINK_LOST and not d.send
    # nothing at all heard for over a second: lost, whatever the heartbeat said
    stale = state(8.8)
    assert sup.decide(10.0, stale, 9.9, True, False).mode == RuntimeMode.LINK_LOST
    assert sup.decide(10.0, None, 9.9, True, False).mode == RuntimeMode.LINK_LOST
    d = sup.decide(11.0, state(11.0), 10.9, True, False)
    assert d.mode == RuntimeMode.ACTIVE and d.send


def test_stale_telemetry_sends_one_stop(sup):
    d1 = sup.decide(10.0, state(10.0, att=9.0), 9.9, True, False)
    d2 = sup.decide(10.1, state(10.1, att=9.0), 10.0, True, False)
    assert d1.mode == RuntimeMode.TELEMETRY_STALE and d1.send_stop_once and not d1.send
    assert not d2.send_stop_once and not d2.send
    # position only matters when the vehicle has a position estimate
    d3 = sup.decide(11.0, state(11.0, pos=5.0, position_valid=False), 10.9, True, False)
    assert d3.mode == RuntimeMode.ACTIVE
    d4 = sup.decide(11.1, state(11.1, pos=5.0, position_valid=True), 11.0, True, False)
    assert d4.mode == RuntimeMode.TELEMETRY_STALE


@pytest.mark.parametrize("kw", [{"armed": False}, {"mode": "MANUAL"}])
def test_pilot_override_is_sticky_until_resume(sup, kw):
    d = sup.decide(10.0, state(10.0, **kw), 9.9, True, False)
    assert d.mode == RuntimeMode.PILOT_OVERRIDE and not d.send
    # even once the vehicle looks nominal again, we do not take control back by ourselves
    d = sup.decide(11.0, state(11.0), 10.9, True, False)
    assert d.mode == RuntimeMode.PILOT_OVERRIDE and not d.send
    sup.resume()
    assert sup.decide(12.0, state(12.0), 11.9, True, False).mode == RuntimeMode.WAITING


def test_stale_perception_ramps_to_zero(sup):
    scales = []
    for k in range(30):
        t = 10.0 + 0.1 * k
        d = sup.decide(t, state(t), 8.5, True, False)
        assert d.mode == RuntimeMode.NO_PERCEPTION and d.send
        scales.append(d.command_scale)
    assert scales[0] == pytest.approx(1.0)
    assert scales[3] == pytest.approx(1 - 0.3 / 0.5)
    assert all(b <= a for a, b in itertools.pairwise(scales))
    assert scales[-1] == 0.0
    # fresh perception again: nominal, full command
    assert sup.decide(13.0, state(13.0), 13.0, True, False).command_scale == 1.0


def test_planner_failure_and_completion(sup):
    assert sup.decide(10.0, state(10.0), 9.9, False, False).mode == RuntimeMode.PLANNER_FALLBACK
    d = sup.decide(10.1, state(10.1), 10.0, True, True)
    assert d.mode == RuntimeMode.COMPLETE and d.command_scale == 0.0
    assert [e[1] for e in sup.events] == ["planner_fallback", "complete"]


def test_not_engaged_sends_nothing():
    s = Supervisor(WatchdogConfig())
    d = s.decide(1.0, state(1.0), 1.0, True, False)
    assert d.mode == RuntimeMode.WAITING and not d.send

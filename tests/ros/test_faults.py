"""The fault matrix on the ROS path: the graph's reactions, counted at the simulated autopilot.

One ``fishaware ros launch --sim --scenario transit --faults FILE`` run (its own process, sim
time, lockstep) goes through the closed loop's faults one after another (sim seconds):

- 3-5.5 s, camera blackout: ``no_perception`` after 1 s, the command ramped to zero over
  0.5 s, then zero setpoints;
- 6.5-7.5 s, the planner handed an invalid forecast: ``planner_fallback``, HOLD/BACK_AWAY;
- 8.5-10 s, garbage observations (NaN rows, bad covariances): refused and counted;
- 11-13 s, telemetry loss (the autopilot's downlink): ``link_lost``, nothing reaches it;
- 15.5 s, a pilot switches the autopilot to MANUAL: ``pilot_override``, then no sticks or
  setpoints at all.

A second, short run reboots the autopilot at 6 s: ``link_lost``, then ``pilot_override`` (it
comes back disarmed in MANUAL), and nothing but stream-rate requests reaches it afterwards.
These are the reactions ``sim_tests/test_sil_faults.py`` asserts on the runtime path.
The test client then calls ``/controller/engage`` (the vehicle is taken back, GUIDED and armed)
and ``/controller/disengage``: exactly one zero setpoint, a disarm, then nothing. What reached
the autopilot comes from its own log of received messages (``SimAutopilot.received``), written
into the run's metrics with the controller's tick trace.
"""

import json

import numpy as np
import pytest
import yaml

from tests.ros.graph_helpers import start_launch, stop_launch, wait_for

pytestmark = pytest.mark.ros

MOTION = {"MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED"}
ARM_DISARM = 400  # MAV_CMD_COMPONENT_ARM_DISARM
SET_MESSAGE_INTERVAL = 511  # MAV_CMD_SET_MESSAGE_INTERVAL: telemetry rates, moves nothing
FAULTS = {
    "camera_blackout_s": [3.0, 5.5],
    "planner_failure_s": [6.5, 7.5],
    "garbage_observations_s": [8.5, 10.0],
    "telemetry_loss_s": [11.0, 13.0],
    "pilot_mode_switch_at_s": 15.5,
}


def _trigger(node, name, timeout_s=30.0):
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, name)
    assert wait_for(node, client.service_is_ready, timeout_s), f"no service {name}"
    future = client.call_async(Trigger.Request())
    assert wait_for(node, future.done, timeout_s), f"{name} did not answer"
    return future.result()


def _start_faulted(tmp, faults, duration_s, client):
    """Launch ``ros launch --sim`` (transit, seed 0, rate 3) with ``faults``; a client node that
    collects ``(sim stamp, mode)`` from the status topic. Returns (proc, metrics path, node,
    status list); rclpy is initialised here, the caller shuts it down."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from bridge.ros import common, convert

    (tmp / "faults.yaml").write_text(yaml.safe_dump(faults))
    metrics_path = tmp / "metrics.json"
    proc = start_launch(
        "--sim", "--scenario", "transit", "--seed", "0", "--rate", "3",
        "--faults", str(tmp / "faults.yaml"), "--metrics-out", str(metrics_path),
        "--duration", str(duration_s),
    )  # fmt: skip
    rclpy.init()
    node = Node(client)
    status = []  # (sim stamp, mode)

    def _on_status(msg):
        for st in msg.status:
            status.append((convert.stamp_to_s(msg.header.stamp), st.message))

    node.create_subscription(DiagnosticArray, common.STATUS, _on_status, 50)
    return proc, metrics_path, node, status


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The faulted run: its metrics and the client's service answers (sim time stamps)."""
    import rclpy

    proc, metrics_path, node, status = _start_faulted(
        tmp_path_factory.mktemp("ros_faults"), FAULTS, 150, "fault_client"
    )
    answers = {}
    try:

        def reached(t_s, mode=None):
            return lambda: (
                proc.poll() is not None
                or any(t >= t_s and (mode is None or m == mode) for t, m in status)
            )

        assert wait_for(node, reached(17.5, "pilot_override"), 120.0), status[-3:]
        answers["engage_request_s"] = status[-1][0]
        answers["engage"] = _trigger(node, "/controller/engage")
        t_engaged = status[-1][0]
        assert wait_for(node, reached(t_engaged + 2.0, "active"), 60.0), status[-3:]
        answers["disengage"] = _trigger(node, "/controller/disengage")
        t_dis = status[-1][0]
        answers["again"] = _trigger(node, "/controller/disengage")
        assert wait_for(node, reached(t_dis + 2.0), 60.0), status[-3:]
    finally:
        node.destroy_node()
        rclpy.shutdown()
        code, _took_s, out = stop_launch(proc, timeout_s=20.0)
    print(out[-2500:])
    assert code == 0, out[-3000:]
    m = json.loads(metrics_path.read_text())
    print({k: getattr(a, "message", a) for k, a in answers.items()})
    return m, answers


@pytest.fixture(scope="module")
def reboot_run(tmp_path_factory):
    """A second, short run: the autopilot reboots at 6 s (silent for 2 s, back disarmed in
    MANUAL, its streams at their defaults)."""
    import rclpy

    proc, metrics_path, node, status = _start_faulted(
        tmp_path_factory.mktemp("ros_reboot"), {"autopilot_reboot_at_s": 6.0}, 120, "reboot_client"
    )
    try:
        done = lambda: proc.poll() is not None or any(t >= 11.0 for t, _ in status)  # noqa: E731
        assert wait_for(node, done, 120.0), status[-3:]
    finally:
        node.destroy_node()
        rclpy.shutdown()
        code, _took_s, out = stop_launch(proc, timeout_s=20.0)
    assert code == 0, out[-3000:]
    return json.loads(metrics_path.read_text())


def test_autopilot_reboot_is_a_pilot_override_never_rearmed(reboot_run):
    m = reboot_run
    ev = _events(m)
    lost = [t for t, md in ev if md == "link_lost" and t >= 6.0]
    override = [t for t, md in ev if md == "pilot_override" and t >= 6.0]
    # what reached it after the reboot, but the link's stream-rate requests (telemetry only)
    after = [
        r
        for r in _received(m, MOTION | {"COMMAND_LONG", "SET_MODE"}, 6.0)
        if r.get("command") != SET_MESSAGE_INTERVAL
    ]
    streams = len(_received(m, {"COMMAND_LONG"}, 6.0)) - len(after)
    print(
        f"reboot at 6 s: link_lost {lost[:1]}, pilot_override {override[:1]}; reached the "
        f"rebooted autopilot: {streams} stream-rate requests, other {[r['kind'] for r in after]}"
    )
    assert lost and 6.0 < lost[0] <= 7.2  # nothing heard for the link timeout
    assert override and override[0] > lost[0]  # back disarmed in MANUAL: not ours any more
    # the rebooted vehicle gets nothing from us: no sticks, setpoints, arming or mode change
    assert after == []
    assert not m["ros"]["end_armed"]
    assert {k["kind"] for k in m["ros"]["ticks"] if k["t_s"] > override[0]} == {"none"}


def _events(m):
    return [(t, mode) for t, mode, _ in m["ros"]["controller_events"]]


def _ticks(m, t0, t1):
    return [k for k in m["ros"]["ticks"] if t0 <= k["t_s"] <= t1]


def _received(m, kinds, t0=-np.inf, t1=np.inf):
    return [r for r in m["ros"]["received"] if r["kind"] in kinds and t0 < r["stamp_s"] <= t1]


def _first(m, mode, after_s):
    return min(t for t, md in _events(m) if md == mode and t >= after_s)


def test_camera_blackout_ramps_the_command_to_zero_and_recovers(run):
    m, _ = run
    t_np = _first(m, "no_perception", 3.0)
    ramp = [k["sent_speed_m_s"] for k in _ticks(m, t_np + 0.05, t_np + 0.45)]
    held = [k["sent_speed_m_s"] for k in _ticks(m, t_np + 0.55, 5.45)]  # frames again at 5.5
    at_ap = [np.linalg.norm(r["velocity_m_s"]) for r in _received(m, MOTION, t_np + 0.6, 5.45)
             if r["velocity_m_s"] is not None]  # fmt: skip
    print(f"no_perception at {t_np:.2f} s; sent {np.round(ramp, 3)} then {np.round(held, 3)}; "
          f"setpoint speeds at the autopilot while held: {np.round(at_ap, 3)}")  # fmt: skip
    assert 3.9 <= t_np <= 4.6  # 1 s of no perception (plus the tick)
    assert len(ramp) >= 3 and np.all(np.diff(ramp) < 0)
    assert len(held) >= 4 and max(held) < 1e-9
    assert len(at_ap) >= 4 and max(at_ap) < 1e-9
    assert any(md == "active" and 5.5 <= t <= 6.5 for t, md in _events(m))


def test_planner_failure_sends_the_fallback_command(run):
    m, _ = run
    t_fb = _first(m, "planner_fallback", 6.5)
    kinds = {k["kind"] for k in _ticks(m, 6.65, 7.4)}
    print(f"planner_fallback at {t_fb:.2f} s; kinds in the window {kinds}")
    assert t_fb <= 6.75 and kinds and kinds <= {"hold", "back_away"}
    assert m["ros"]["controller_counts"]["planner_fallbacks"] >= 8
    assert m["min_clearance_body_lengths"] >= 1.0


def test_garbage_observations_are_refused_and_counted(run):
    m, _ = run
    rejected = m["ros"]["controller_counts"]["tracker_rejected"]
    fallbacks = [k for k in _ticks(m, 8.6, 10.0) if k["kind"] in ("hold", "back_away")]
    print(f"tracker rejected {rejected}; fallback ticks in the window {len(fallbacks)}")
    assert rejected.get("row_not_finite", 0) >= 25  # one NaN row per frame, 25 fps for 1.5 s
    assert rejected.get("row_cov_not_positive_definite", 0) >= 25
    assert len(fallbacks) <= 2


def test_telemetry_loss_sends_nothing_until_heard_again(run):
    m, _ = run
    t_lost = _first(m, "link_lost", 11.0)
    during = _received(m, MOTION, t_lost + 0.05, 13.0)
    # (at 13.0 the downlink is back: the telemetry is stale then, and one stop goes out)
    sent = [k for k in _ticks(m, t_lost, 12.95) if k["sent_speed_m_s"] is not None]
    back = [t for t, md in _events(m) if md == "active" and 13.0 <= t <= 15.5]
    print(
        f"link_lost at {t_lost:.2f} s; motion messages received until 13 s: {len(during)}; "
        f"active again at {back}"
    )
    assert 11.0 <= t_lost <= 12.2
    assert not during and not sent
    assert back


def test_pilot_mode_switch_then_nothing_reaches_the_autopilot(run):
    m, answers = run
    t_switch = FAULTS["pilot_mode_switch_at_s"]
    t_det = _first(m, "pilot_override", t_switch)
    t_engage = answers["engage_request_s"]
    before = _received(m, MOTION, t_switch, t_det + 0.05)
    after = _received(m, MOTION, t_det + 0.05, t_engage)
    print(
        f"pilot switch at {t_switch} s, seen at {t_det:.2f} s (next heartbeat); motion "
        f"messages in between {len(before)}, after {len(after)} until the engage request at "
        f"{t_engage:.2f} s"
    )
    assert t_det - t_switch <= 1.2  # the autopilot's 1 Hz heartbeat, plus a tick
    assert t_engage - t_det >= 1.0  # the check below covers a real stretch of time
    assert after == []
    assert not _received(m, {"COMMAND_LONG"}, t_det, t_engage)


def test_engage_on_request_then_disengage_hands_back_cleanly(run):
    m, answers = run
    assert answers["engage"].success, answers["engage"].message
    assert answers["disengage"].success, answers["disengage"].message
    assert "zero setpoint sent" in answers["disengage"].message
    assert "disarmed" in answers["disengage"].message
    assert answers["again"].success and "nothing sent" in answers["again"].message
    t_dis = max(t for t, md, why in m["ros"]["controller_events"] if why == "disengaged on request")
    motion = _received(m, MOTION, t_dis)
    zero = [r for r in motion if r["velocity_m_s"] is not None and not any(r["velocity_m_s"])]
    disarm = [r for r in _received(m, {"COMMAND_LONG"}, t_dis) if r["command"] == ARM_DISARM]
    seen = [(r["kind"], r["velocity_m_s"]) for r in motion]
    print(f"disengaged at {t_dis:.2f} s: motion messages after {seen}, disarm commands "
          f"{len(disarm)}; end armed {m['ros']['end_armed']}")  # fmt: skip
    # Before the zero setpoint only what was already on its way (a tick's command, a keepalive).
    assert len(zero) == 1 and motion[-1] is zero[0]
    # (the world runs up to two ticks past the controller's clock; it reads at its next step)
    assert all(r["stamp_s"] <= t_dis + 0.22 for r in motion)
    assert disarm and disarm[0]["stamp_s"] >= zero[0]["stamp_s"]
    assert not _received(m, MOTION | {"COMMAND_LONG"}, disarm[-1]["stamp_s"])
    assert not m["ros"]["end_armed"]
    assert {k["kind"] for k in m["ros"]["ticks"] if k["t_s"] > t_dis} == {"none"}

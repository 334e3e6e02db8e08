"""``fishaware ros launch --url``: connects and publishes, but arms and engages only on request.

A simulated ArduSub runs in this process (``sim_tests.autopilot.start_sim_autopilot``, wall
clock); the graph in its own process connects to it. For the first seconds the controller
publishes odometry and its status (``waiting``), and nothing that could move the vehicle or
change its state reaches the autopilot (counted there: no sticks, no setpoints, no arming, no
mode change; only the stream-rate requests of the connection). ``/controller/engage`` then
arms it in GUIDED (holding still: no perception runs), and the launcher's stop hands it back
(zero setpoint, disarmed).
"""

import time

import pytest

from tests.ros.graph_helpers import start_launch, stop_launch, wait_for

pytestmark = pytest.mark.ros

MOTION = ("MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED")
ARM_DISARM, DO_SET_MODE = 400, 176


def test_url_graph_engages_only_when_asked_and_hands_back_at_stop():
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    from bridge.ros import common
    from sim_tests.autopilot import start_sim_autopilot

    server = start_sim_autopilot()
    ap = server.autopilot
    proc = start_launch("--url", server.client_url, "--duration", "60")
    rclpy.init()
    node = Node("engage_client")
    odom, modes = [], []
    node.create_subscription(Odometry, common.ODOMETRY, odom.append, common.STATE_QOS)
    node.create_subscription(
        DiagnosticArray, common.STATUS, lambda m: modes.append(m.status[0].message), 20
    )
    engage = node.create_client(Trigger, "/controller/engage")
    try:
        assert wait_for(node, lambda: len(odom) >= 5 or proc.poll() is not None, 60.0)
        t_connected = ap.now_s
        wait_for(node, lambda: False, 3.0)  # connected and publishing, nobody asked to engage
        with server.lock:
            before = ap.received(since_s=-1e9)
            armed_before, mode_before = ap.armed, ap.mode.name
        assert wait_for(node, engage.service_is_ready, 10.0)
        future = engage.call_async(Trigger.Request())
        assert wait_for(node, future.done, 30.0)
        answer = future.result()
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end and not (ap.armed and modes and modes[-1] != "waiting"):
            rclpy.spin_once(node, timeout_sec=0.05)
        with server.lock:
            armed_after, mode_after = ap.armed, ap.mode.name
    finally:
        node.destroy_node()
        rclpy.shutdown()
        code, _took_s, out = stop_launch(proc, timeout_s=15.0)
        with server.lock:
            end_armed = ap.armed
        server.stop()
    print(out[-1500:])
    kinds = sorted({(r.kind, r.command) for r in before})
    print(f"before the request ({ap.now_s - t_connected:.1f} s after the first odometry): "
          f"armed {armed_before}, mode {mode_before}, received {kinds}; engage: "
          f"{answer.message}; then armed {armed_after}, {mode_after}, status {modes[-1]}; "
          f"after the stop armed {end_armed}")  # fmt: skip
    assert code == 0, out[-3000:]
    assert "not engaged: call /controller/engage" in out
    assert not armed_before and mode_before == "MANUAL"
    assert not [r for r in before if r.kind in MOTION]
    assert not [r for r in before if r.command in (ARM_DISARM, DO_SET_MODE)]
    assert {m for m in modes[:5]} == {"waiting"}
    assert answer.success and "GUIDED" in answer.message
    # Engaged; with no fish source at all it holds still (the runtime's no-perception rule).
    assert armed_after and mode_after == "GUIDED" and modes[-1] == "no_perception"
    assert "disengaged: zero setpoint sent, disarmed" in out and not end_armed

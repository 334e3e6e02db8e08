"""The controller node in this process: observations from its subscription reach the runtime.

An observation usually arrives before the telemetry that covers its stamp (the image was exposed
after the last telemetry the link decoded). The runtime's controller holds it until the pose at
its stamp is known (``control.core``: frames wait for telemetry that brackets them); tracking
it at once dropped it as ``frame_no_pose`` (3-5 of 18 frames in the graph test). Here the node's
own subscription callback takes the clouds and a stand-in link plays the vehicle, and the node's
runtime is stepped by hand at chosen times.
"""

import numpy as np
import pytest

pytestmark = pytest.mark.ros


class _Link:
    """A vehicle link whose telemetry the test sets (not engaged: nothing is ever sent)."""

    url = "test:link"

    def __init__(self):
        self.state = None
        self.sent = []

    def latest_state(self, max_age_s):
        return self.state

    def send_velocity(self, cmd):
        self.sent.append(cmd)
        return True

    def stop(self):
        self.sent.append("stop")
        return True


def _state(t, t0):
    from fishaware.frames import Frame
    from fishaware.pose import Pose
    from fishaware.types import VehicleState

    north = 0.1 * (t - t0)
    pose = Pose.from_rpy(0.0, 0.0, 0.0, [north, 0.0, 5.0], Frame.WORLD_NED, Frame.BODY_FRD)
    return VehicleState(
        t, pose, np.array([0.1, 0, 0]), 0.0, True, "GUIDED", True, t, t, t, t
    )  # fmt: skip


def _cloud(t, z, frame_id=None):
    from sensor_msgs.msg import PointCloud2

    from bridge.ros import convert
    from bridge.ros.messages import fill_message
    from fishaware.frames import Frame
    from fishaware.types import FishObservations

    obs = FishObservations(
        t, Frame.CAM_LEFT_OPTICAL, np.array([[0.0, 0.0, z]]), np.diag([1e-4] * 3)[None],
        np.array([1]), np.array([0.3]), np.array([0.01]),
    )  # fmt: skip
    d = convert.observation_cloud(obs)
    if frame_id is not None:
        d["header"]["frame_id"] = frame_id
    return fill_message(PointCloud2(), d)


def test_an_observation_newer_than_the_telemetry_waits_for_its_pose():
    import rclpy

    from bridge.ros.controller_node import ControllerNode
    from bridge.settings import load_settings

    rclpy.init()
    try:
        link = _Link()
        node = ControllerNode(link, load_settings(None))
        c = node.runtime.controller
        t0 = 100.0

        def tick(now_s, telemetry_s):
            link.state = _state(telemetry_s, t0)
            return node.runtime.step(now_s)

        for k in range(10):  # poses up to t0 + 0.45 s
            tick(t0 + 0.05 * k, t0 + 0.05 * k)
        node._on_obs(_cloud(t0 + 0.60, 1.4))  # arrives first, stamped later
        node._on_obs(_cloud(t0 + 0.40, 1.5))  # covered by the poses
        r = tick(t0 + 0.45, t0 + 0.45)
        assert r.decision.n_observation_frames == 1  # 0.40; 0.60 waits for its tick
        r = tick(t0 + 0.62, t0 + 0.50)  # 0.60 handed over, but no pose at its stamp yet
        assert r.decision.n_observation_frames == 0
        r = tick(t0 + 0.66, t0 + 0.65)  # now it is covered
        rejected = {k: v for k, v in c.tracker.rejected.items() if v}
        north = c.tracks.position_m[0, 0]
        print(f"frames {c.counters.observation_frames}, without pose "
              f"{c.counters.frames_without_pose}, rejected {rejected}, fish north {north:.3f} m "
              "(frames: 1.760 then 1.680 m, the track fused between)")  # fmt: skip
        assert r.decision.n_observation_frames == 1 and c.counters.observation_frames == 2
        assert c.counters.frames_without_pose == 0 and "frame_no_pose" not in rejected
        assert len(c.tracks) == 1 and 1.6 < north < 1.77
        # A cloud in another frame is refused by the node and counted, never queued.
        node._on_obs(_cloud(t0 + 1.45, 1.0, frame_id="odom"))
        assert node.refused_messages == 1 and node.source.poll(1e9) == []
        assert link.sent == []  # never engaged: nothing was sent
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_observation_source_hands_frames_over_in_stamp_order_once_due():
    from bridge.ros.controller_node import RosObservationSource
    from fishaware.types import FishObservations

    src = RosObservationSource(max_frames=3)
    for t in (0.3, 0.1, 0.2, 0.5):
        src.push(FishObservations.empty(t))
    assert src.dropped == 1  # the oldest, 0.1
    assert [o.stamp_s for o in src.poll(0.35)] == [0.2, 0.3]
    assert src.poll(0.35) == []
    assert [o.stamp_s for o in src.poll(0.5)] == [0.5]

"""The tracker node pairs each observation with the pose at its stamp, waiting for it if needed.

An observation usually arrives before the odometry that covers its stamp (the image was exposed
after the last telemetry the bridge forwarded). Tracking it at once dropped it as
``frame_no_pose``: in the graph test 3-5 of 18 frames, and the track lagged the fish.
"""

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def test_an_observation_newer_than_the_odometry_waits_for_its_pose():
    import rclpy
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2

    from bridge.ros import convert
    from bridge.ros.messages import fill_message
    from bridge.ros.nodes import FishTrackerNode
    from estimation.config import EstimationConfig
    from fishaware.frames import Frame
    from fishaware.pose import Pose
    from fishaware.rig import StereoRigConfig
    from fishaware.types import FishObservations, VehicleState

    def odom(t):
        north = 0.1 * (t - t0)
        pose = Pose.from_rpy(0.0, 0.0, 0.0, [north, 0.0, 5.0], Frame.WORLD_NED, Frame.BODY_FRD)
        state = VehicleState(t, pose, np.array([0.1, 0, 0]), 0.0, True, "GUIDED", True)
        return fill_message(Odometry(), convert.odometry(state))

    def cloud(t, z):
        obs = FishObservations(
            t, Frame.CAM_LEFT_OPTICAL, np.array([[0.0, 0.0, z]]), np.diag([1e-4] * 3)[None],
            np.array([1]), np.array([0.3]), np.array([0.01]),
        )  # fmt: skip
        return fill_message(PointCloud2(), convert.observation_cloud(obs))

    rclpy.init()
    try:
        node = FishTrackerNode(EstimationConfig(), StereoRigConfig(), 3.8, pose_wait_s=1e9)
        published = []
        node.publish = published.append
        t0 = node.get_clock().now().nanoseconds * 1e-9 - 0.9  # the frames are recent
        for k in range(10):
            node._on_odom(odom(t0 + 0.05 * k))  # poses up to t0 + 0.45 s
        node._on_obs(cloud(t0 + 0.40, 1.5))  # covered: tracked at once
        node._on_obs(cloud(t0 + 0.60, 1.4))  # 0.15 s past the newest pose: waits
        assert len(published) == 1 and len(node._pending) == 1
        node._on_odom(odom(t0 + 0.50))  # not yet covered
        assert len(published) == 1
        node._on_odom(odom(t0 + 0.65))  # now it is
        rejected = {k: v for k, v in node.tracker.rejected.items() if v}
        print(f"published {len(published)}, pending {len(node._pending)}, rejected {rejected}")
        assert len(published) == 2 and not node._pending and "frame_no_pose" not in rejected
        north = published[-1].position_m[0, 0]
        print(f"fish north {north:.3f} m (frames: 1.760 then 1.680 m, track fused between)")
        assert 1.6 < north < 1.77
        # Without odometry an observation is not held for ever: after pose_wait_s it is given
        # to the tracker, which refuses it with a counted reason.
        node.pose_wait_s = 0.0
        node._on_obs(cloud(t0 + 0.8, 1.0))  # past, but 0.15 s beyond the newest pose
        assert not node._pending and node.tracker.rejected["frame_no_pose"] == 1
        node.destroy_node()
    finally:
        rclpy.shutdown()

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from bridge.recording import McapRecorder, message_definition
from bridge.ros import convert
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import FishObservations, FishTracks, TrackStatus, VehicleState, VelocityCommand


def _state(t):
    pose = Pose.from_rpy(0, 0, np.pi / 2, [10.0, 5.0, 8.0], Frame.WORLD_NED, Frame.BODY_FRD)
    return VehicleState(t, pose, [0.0, 0.3, 0.1], 0.2, True, "GUIDED", True)


def _tracks(t):
    return FishTracks(
        t,
        Frame.WORLD_NED,
        [7, 9],
        [[1, 2, 3], [4, 5, 6]],
        [[0.5, 0, 0], [0, 0.5, 0]],
        np.tile(np.eye(6) * 0.04, (2, 1, 1)),
        [0.44, 0.5],
        [0.04, 0.05],
        [TrackStatus.CONFIRMED, TrackStatus.COASTING],
        [0.0, 0.5],
    )


def test_message_definitions_include_dependencies():
    text = message_definition("nav_msgs/Odometry")
    for dep in ("std_msgs/Header", "geometry_msgs/PoseWithCovariance", "geometry_msgs/Quaternion"):
        assert f"MSG: {dep}" in text


def test_round_trip_through_mcap(tmp_path):
    path = tmp_path / "run.mcap"
    obs = FishObservations(
        1.0, Frame.CAM_LEFT_OPTICAL, [[0.1, 0.2, 1.5]], np.eye(3)[None] * 1e-4, [3], [0.44], [0.05]
    )
    with McapRecorder(path, {"scenario": "unit"}) as rec:
        for k in range(3):
            t = 1.0 + 0.1 * k
            rec.write("/fishaware/odometry", convert.odometry(_state(t)), t)
            rec.write("/fishaware/fish", convert.fish_cloud(_tracks(t)), t)
            rec.write("/fishaware/fish_markers", convert.fish_markers(_tracks(t), 3.8), t)
            cmd = VelocityCommand(t, Frame.WORLD_NED, [0.0, 0.3, 0.0], 0.1)
            rec.write("/fishaware/cmd_vel", convert.twist_stamped(cmd, np.pi / 2), t)
            rec.write("/fishaware/observations", convert.observation_cloud(obs), t)
            rec.write(
                "/fishaware/status",
                convert.diagnostic_array(t, [("planner", 0, "ok", {"solve_ms": "3.1"})]),
                t,
            )
            rec.write("/fishaware/plan", convert.path(t, np.zeros((4, 3)), np.zeros(4)), t)
    got = {}
    for m in read_ros2_messages(str(path)):
        got.setdefault(m.channel.topic, []).append(m.ros_msg)
    assert {k: len(v) for k, v in got.items()} == {k: 3 for k in got} and len(got) == 7
    odo = got["/fishaware/odometry"][0]
    # NED (10 N, 5 E, 8 down) -> ENU (5, 10, -8); heading east -> ENU yaw 0 (identity quaternion)
    p = odo.pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((5.0, 10.0, -8.0))
    q = odo.pose.pose.orientation
    assert abs(q.w) == pytest.approx(1.0, abs=1e-9)
    # moving east while facing east: forward in FLU; descending: -z in FLU
    lin = odo.twist.twist.linear
    assert (lin.x, lin.y, lin.z) == pytest.approx((0.3, 0.0, -0.1), abs=1e-12)
    assert odo.twist.twist.angular.z == pytest.approx(-0.2)
    tw = got["/fishaware/cmd_vel"][0].twist
    assert tw.linear.x == pytest.approx(0.3) and tw.angular.z == pytest.approx(-0.1)
    cloud = got["/fishaware/fish"][0]
    arr = np.frombuffer(bytes(cloud.data), dtype=convert.FISH_CLOUD_DTYPE)
    assert arr["id"].tolist() == [7, 9]
    np.testing.assert_allclose(arr["x"], [2, 5]) and np.testing.assert_allclose(arr["z"], [-3, -6])
    np.testing.assert_allclose(arr["sigma"], 0.2, rtol=1e-6)
    assert got["/fishaware/odometry"][0].header.stamp.sec == 1


def test_recorder_never_overwrites(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError, match="expected a new file"):
        McapRecorder(path)
    assert path.read_bytes() == b"precious"

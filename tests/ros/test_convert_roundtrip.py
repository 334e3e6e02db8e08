"""Round trips of the ROS conversions (NED/FRD <-> ENU/FLU) through real rclpy messages."""

import numpy as np
import pytest

from bridge.ros import convert
from bridge.ros.messages import fill_message, to_message
from fishaware.frames import Frame
from fishaware.pose import Pose, rpy_to_matrix
from fishaware.types import FishObservations, FishTracks, VehicleState, VelocityCommand

pytestmark = pytest.mark.ros


def _tracks(rng: np.random.Generator, n: int) -> FishTracks:
    cov = np.zeros((n, 6, 6))
    sig = rng.uniform(0.05, 0.3, n)
    sig_v = rng.uniform(0.05, 0.5, n)
    cov[:, :3, :3] = np.eye(3) * (sig**2)[:, None, None]
    cov[:, 3:, 3:] = np.eye(3) * (sig_v**2)[:, None, None]
    return FishTracks(
        12.25,
        Frame.WORLD_NED,
        rng.integers(0, 1000, n),
        rng.normal(0, 5, (n, 3)),
        rng.normal(0, 0.5, (n, 3)),
        cov,
        rng.uniform(0.3, 0.6, n),
        np.zeros(n),
        rng.integers(0, 3, n),
        np.zeros(n),
    )


def test_fish_cloud_round_trip_through_a_pointcloud2_message():
    rng = np.random.default_rng(1)
    tracks = _tracks(rng, 7)
    msg = to_message("sensor_msgs/PointCloud2", convert.fish_cloud(tracks))
    assert msg.header.frame_id == "odom" and msg.width == 7
    back = convert.tracks_from_fish_cloud(msg)
    err = np.abs(back.position_m - tracks.position_m).max()
    print(f"fish cloud round trip: max position error {err:.2e} m (float32)")
    np.testing.assert_allclose(back.position_m, tracks.position_m, atol=1e-5)
    np.testing.assert_allclose(back.velocity_m_s, tracks.velocity_m_s, atol=1e-6)
    np.testing.assert_array_equal(back.track_id, tracks.track_id)
    np.testing.assert_array_equal(back.status, tracks.status)
    np.testing.assert_allclose(back.cov, tracks.cov, rtol=1e-5, atol=1e-9)
    assert back.stamp_s == pytest.approx(12.25)
    # ENU on the wire: north (NED x) is ROS y, depth (NED z) is minus ROS z.
    arr = np.frombuffer(bytes(msg.data), dtype=convert.FISH_CLOUD_DTYPE)
    np.testing.assert_allclose(arr["y"], tracks.position_m[:, 0], atol=1e-5)
    np.testing.assert_allclose(arr["z"], -tracks.position_m[:, 2], atol=1e-5)


def test_observation_cloud_keeps_the_full_covariance_and_body_length():
    rng = np.random.default_rng(2)
    n = 5
    A = rng.normal(0, 0.05, (n, 3, 3))
    cov = A @ np.swapaxes(A, 1, 2) + 1e-4 * np.eye(3)
    obs = FishObservations(
        3.5,
        Frame.CAM_LEFT_OPTICAL,
        rng.normal([0, 0, 1.5], 0.3, (n, 3)),
        cov,
        np.array([3, -1, 7, 8, 9]),
        np.array([0.4, np.nan, 0.5, 0.45, 0.42]),
        np.array([0.05, np.nan, 0.06, 0.05, 0.04]),
    )
    msg = to_message("sensor_msgs/PointCloud2", convert.observation_cloud(obs))
    back = convert.observations_from_cloud(msg)
    np.testing.assert_allclose(back.cov_m2, obs.cov_m2, rtol=1e-12)
    np.testing.assert_allclose(back.position_m, obs.position_m, atol=1e-6)
    np.testing.assert_array_equal(back.track_id, obs.track_id)
    np.testing.assert_allclose(back.body_length_m, obs.body_length_m, rtol=1e-6)
    assert np.isnan(back.body_length_m[1])
    with pytest.raises(ValueError, match="frame_id"):
        bad = convert.observation_cloud(obs)
        bad["header"]["frame_id"] = "odom"
        convert.observations_from_cloud(bad)


def test_odometry_round_trip_keeps_pose_velocity_and_yaw_rate():
    R = rpy_to_matrix(0.05, -0.1, 2.3)
    state = VehicleState(
        4.0,
        Pose(R, np.array([1.0, -2.0, 8.0]), Frame.WORLD_NED, Frame.BODY_FRD),
        np.array([0.3, 0.1, -0.05]),
        0.2,
        True,
        "GUIDED",
        True,
    )
    msg = to_message("nav_msgs/Odometry", convert.odometry(state))
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    assert msg.pose.pose.position.z == pytest.approx(-8.0)  # ENU up: 8 m deep is z = -8
    assert msg.twist.twist.angular.z == pytest.approx(-0.2)
    back = convert.vehicle_state_from_odometry(msg)
    np.testing.assert_allclose(back.pose.rotation, R, atol=1e-12)
    np.testing.assert_allclose(back.position_m, state.position_m, atol=1e-12)
    np.testing.assert_allclose(back.velocity_m_s, state.velocity_m_s, atol=1e-12)
    assert back.yaw_rate_rad_s == pytest.approx(0.2) and back.position_valid


def test_twist_round_trip_in_body_frame():
    cmd = VelocityCommand(2.0, Frame.WORLD_NED, np.array([0.4, 0.0, 0.1]), -0.3)
    yaw = np.pi / 2  # facing east: a northward command is to the vehicle's left
    msg = to_message("geometry_msgs/TwistStamped", convert.twist_stamped(cmd, yaw))
    assert msg.twist.linear.y == pytest.approx(0.4)  # FLU: left is +y
    assert msg.twist.linear.z == pytest.approx(-0.1)  # FLU: down is -z
    back = convert.velocity_command_from_twist(msg)
    np.testing.assert_allclose(back.velocity_m_s, cmd.in_body(yaw).velocity_m_s, atol=1e-12)
    assert back.yaw_rate_rad_s == pytest.approx(-0.3)


def test_image_and_diagnostics_fill_bytes_fields():
    rng = np.random.default_rng(3)
    arr = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    msg = to_message("sensor_msgs/Image", convert.image(1.0, "camera_left_optical_frame", arr))
    np.testing.assert_array_equal(convert.image_array(msg), arr)
    diag = to_message(
        "diagnostic_msgs/DiagnosticArray", convert.diagnostic_array(1.0, [("x", 2, "bad", {})])
    )
    assert diag.status[0].level == b"\x02"
    with pytest.raises(ValueError, match="expected one of the fields"):
        fill_message(to_message("std_msgs/Header", {}), {"stamp_s": 1.0})

import numpy as np
import pytest

from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import (
    Detections,
    FishForecast,
    FishObservations,
    FishTracks,
    MissionReference,
    StereoFrame,
    VehicleState,
    VelocityCommand,
)


def test_detections_validate_shapes_and_frames():
    d = Detections(1.0, Frame.CAM_LEFT_OPTICAL, [[0, 0, 10, 20]], [0.9], [0], [-1])
    assert len(d) == 1
    np.testing.assert_allclose(d.centre_px, [[5, 10]])
    with pytest.raises(ValueError, match=r"Detections.confidence: expected shape \(1,\)"):
        Detections(1.0, Frame.CAM_LEFT_OPTICAL, [[0, 0, 10, 20]], [0.9, 0.1], [0], [-1])
    with pytest.raises(ValueError, match=r"Detections.camera: expected cam_left_optical"):
        Detections(1.0, Frame.WORLD_NED, [[0, 0, 10, 20]], [0.9], [0], [-1])
    with pytest.raises(ValueError, match=r"x2 >= x1"):
        Detections(1.0, Frame.CAM_LEFT_OPTICAL, [[10, 0, 0, 20]], [0.9], [0], [-1])
    with pytest.raises(ValueError, match=r"finite"):
        Detections(1.0, Frame.CAM_LEFT_OPTICAL, [[np.nan, 0, 10, 20]], [0.9], [0], [-1])


def test_detections_select_keeps_rows_aligned():
    d = Detections(
        0.0,
        Frame.CAM_RIGHT_OPTICAL,
        [[0, 0, 1, 1], [5, 5, 7, 8]],
        [0.2, 0.8],
        [0, 1],
        [3, 4],
        gt_fish_id=[10, 11],
    )
    s = d.select(d.confidence > 0.5)
    assert s.track_id.tolist() == [4] and s.gt_fish_id.tolist() == [11]
    assert s.box_int_px.tolist() == [[5, 5, 7, 8]]


def test_fish_observations_frame_is_left_optical():
    with pytest.raises(ValueError, match=r"FishObservations.frame"):
        FishObservations(
            0.0, Frame.WORLD_NED, np.zeros((1, 3)), np.zeros((1, 3, 3)), [0], [0.4], [0.1]
        )
    with pytest.raises(ValueError, match=r"cov_m2: expected shape \(2, 3, 3\)"):
        FishObservations(
            0.0,
            Frame.CAM_LEFT_OPTICAL,
            np.zeros((2, 3)),
            np.zeros((1, 3, 3)),
            [0, 1],
            [0.4, 0.4],
            [0.1, 0.1],
        )
    assert len(FishObservations.empty(2.0)) == 0


def test_tracks_and_forecast_shapes():
    t = FishTracks.empty(0.0)
    assert len(t) == 0
    f = FishForecast.empty(0.0, np.linspace(0, 1, 5))
    assert f.position_m.shape == (0, 5, 3)
    with pytest.raises(ValueError, match=r"FishTracks.position_m: expected finite"):
        FishTracks(
            0.0,
            Frame.WORLD_NED,
            [1],
            [[np.inf, 0, 0]],
            [[0, 0, 0]],
            np.eye(6)[None],
            [0.4],
            [0.04],
            [1],
            [0.0],
        )


def test_stereo_frame_side_by_side_split():
    img = np.zeros((4, 8, 3), np.uint8)
    img[:, 4:] = 255
    f = StereoFrame.from_side_by_side(img, 1.5)
    assert f.left.shape == (4, 4, 3) and f.right is not None
    assert f.left.max() == 0 and f.right.min() == 255
    with pytest.raises(ValueError, match=r"even width"):
        StereoFrame.from_side_by_side(np.zeros((4, 7), np.uint8), 0.0)
    with pytest.raises(ValueError, match=r"uint8"):
        StereoFrame(0.0, np.zeros((4, 4), np.float32), None)


def test_vehicle_state_and_command():
    pose = Pose.from_rpy(0, 0, np.pi / 2, [1, 2, 3], Frame.WORLD_NED, Frame.BODY_FRD)
    s = VehicleState(10.0, pose, [0, 0, 0], 0.0, True, "GUIDED", True, heartbeat_stamp_s=9.0)
    assert s.depth_m == 3.0 and abs(s.yaw_rad - np.pi / 2) < 1e-12
    assert s.age_s(10.5)["heartbeat"] == 1.5
    cmd = VelocityCommand(10.0, Frame.WORLD_NED, [0.0, 1.0, 0.0], 0.1)
    # heading east, a velocity to the east is straight ahead in the body frame
    np.testing.assert_allclose(cmd.in_body(np.pi / 2).velocity_m_s, [1, 0, 0], atol=1e-12)
    with pytest.raises(ValueError, match=r"finite"):
        VelocityCommand(0.0, Frame.WORLD_NED, [np.nan, 0, 0], 0.0)
    stop = VelocityCommand.stop(3.0)
    assert not np.any(stop.velocity_m_s) and stop.yaw_rate_rad_s == 0.0
    with pytest.raises(ValueError, match=r"T_world_ned_body_frd"):
        VehicleState(0.0, pose.inverse(), [0, 0, 0], 0.0, False, "MANUAL", False)


def test_mission_reference_validates_progress():
    with pytest.raises(ValueError, match=r"progress"):
        MissionReference(0.0, [0.0], [[0, 0, 0]], [0.0], [[0, 0, 0]], 1.5, False)

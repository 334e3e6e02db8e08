"""Pose history: interpolation at image stamps, counted refusals, and why it matters."""

import numpy as np
import pytest
from est_simdata import stereo_fix

from estimation.config import PoseHistoryConfig, TrackerConfig
from estimation.pose_history import (
    REASON_FUTURE,
    REASON_GAP,
    REASON_TELEMETRY_DUPLICATE,
    REASON_TELEMETRY_OUT_OF_ORDER,
    REASON_TOO_OLD,
    PoseHistory,
)
from estimation.tracker import FishTracker
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig
from fishaware.types import FishObservations, VehicleState

YAW_RATE_RAD_S = 0.5
SURGE_M_S = 0.3


def _vehicle(t):
    """T_world_body of a vehicle turning at 0.5 rad/s while surging at 0.3 m/s (exact arc)."""
    yaw = YAW_RATE_RAD_S * t
    r = SURGE_M_S / YAW_RATE_RAD_S
    pos = [r * np.sin(yaw), r * (1.0 - np.cos(yaw)), 4.0]
    return Pose.from_rpy(0.0, 0.0, yaw, pos, Frame.WORLD_NED, Frame.BODY_FRD)


def _history(rate_hz=10.0, duration_s=20.0):
    h = PoseHistory(PoseHistoryConfig(duration_s=30.0))
    for t in np.arange(0.0, duration_s, 1.0 / rate_hz):
        state = VehicleState(
            float(t), _vehicle(t), np.zeros(3), YAW_RATE_RAD_S, True, "GUIDED", True
        )
        assert h.add_state(state)
    return h


def test_interpolation_matches_the_true_pose_between_samples():
    h = _history()
    worst_rot = worst_pos = 0.0
    for t in np.linspace(0.05, 19.8, 97):
        got, want = h.at(float(t)), _vehicle(float(t))
        worst_rot = max(worst_rot, float(np.max(np.abs(got.rotation - want.rotation))))
        worst_pos = max(worst_pos, float(np.max(np.abs(got.translation_m - want.translation_m))))
    print(f"interpolated pose error: rotation {worst_rot:.1e}, position {worst_pos * 1e3:.2f} mm")
    # SLERP is exact for a constant yaw rate; fishaware's switches to normalised lerp for
    # quaternions closer than acos(0.9995), which costs < 1e-6 here.
    assert worst_rot < 1e-6
    assert worst_pos < 2e-3  # chord vs arc over 0.1 s at 0.3 m/s and 0.5 rad/s


def test_refusals_are_counted_never_paired_with_a_wrong_pose():
    h = PoseHistory(PoseHistoryConfig(duration_s=2.0, future_tolerance_s=0.05, max_gap_s=0.5))
    for t in [0.0, 0.1, 0.2, 0.3, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1]:
        h.add(t, _vehicle(t))
    assert not h.add(1.0, _vehicle(1.0))
    assert not h.add(2.1, _vehicle(2.1))
    assert h.at(-5.0) is None
    assert h.at(0.05) is None  # dropped from the 2 s buffer
    assert h.at(2.2) is None  # beyond the 0.05 s future tolerance
    assert h.at(2.12) is not None  # extrapolated inside the tolerance
    h2 = PoseHistory(PoseHistoryConfig(duration_s=10.0, max_gap_s=0.5))
    for t in [0.0, 0.1, 1.5]:
        h2.add(t, _vehicle(t))
    assert h2.at(0.8) is None  # inside a 1.4 s telemetry gap
    print(dict(h.rejected), dict(h2.rejected))
    assert h.rejected[REASON_TELEMETRY_OUT_OF_ORDER] == 1
    assert h.rejected[REASON_TELEMETRY_DUPLICATE] == 1
    assert h.rejected[REASON_TOO_OLD] == 2
    assert h.rejected[REASON_FUTURE] == 1
    assert h2.rejected[REASON_GAP] == 1
    with pytest.raises(ValueError, match="T_world_ned_body_frd"):
        h.add(3.0, Pose.identity(Frame.WORLD_NED, Frame.CAM_LEFT_OPTICAL))


def test_interpolated_pose_beats_latest_pose_when_turning():
    """Image stamps fall between 10 Hz telemetry samples and results arrive 0.3 s late."""
    rng = np.random.default_rng(5)
    h = _history()
    T_body_cam = StereoRigConfig().T_body_cam()
    # A still fish that the camera, sweeping at 0.5 rad/s, sees from t = 1.0 s to 3.4 s.
    fish_world = (_vehicle(2.2) @ T_body_cam).apply(np.array([[0.1, 0.1, 2.0]]))
    latency_s = 0.3
    errs = {"interpolated": [], "latest": []}
    tracked = {}
    for mode in ("interpolated", "latest"):
        tracker = FishTracker(TrackerConfig(model="cv"), T_body_cam=T_body_cam)
        for t in np.arange(1.03, 3.4, 0.1):
            T_true = _vehicle(float(t)) @ T_body_cam
            p_cam = T_true.inverse().apply(fish_world)
            z, cov = stereo_fix(p_cam, rng)
            now = float(t) + latency_s
            # What the telemetry holds when the result arrives: samples up to `now`.
            latest = h.at(np.floor(now * 10.0) / 10.0)
            T_used = (
                h.T_world_cam(float(t), T_body_cam)
                if mode == "interpolated"
                else latest @ T_body_cam
            )
            errs[mode].append(float(np.linalg.norm(T_used.apply(z)[0] - fish_world[0])))
            obs = FishObservations(
                float(t), Frame.CAM_LEFT_OPTICAL, z, cov, [1], [np.nan], [np.nan]
            )
            pose_arg = h if mode == "interpolated" else T_used
            out = tracker.step(obs, pose_arg, now)
        tracked[mode] = float(
            np.linalg.norm(tracker.tracks_at(tracker.time_s).position_m[0] - fish_world[0])
        )
    e_i, e_l = np.mean(errs["interpolated"]), np.mean(errs["latest"])
    print(
        f"vehicle turning at {YAW_RATE_RAD_S} rad/s, fish 2 m away, results {latency_s} s late: "
        f"mean fix error {e_i * 100:.1f} cm with the interpolated pose vs {e_l * 100:.1f} cm with "
        f"the latest pose; final track error {tracked['interpolated'] * 100:.1f} cm vs "
        f"{tracked['latest'] * 100:.1f} cm"
    )
    assert e_l > 5.0 * e_i
    assert tracked["interpolated"] < 0.03
    assert tracked["latest"] > 3.0 * tracked["interpolated"]
    assert len(out) == 1

"""MissionTracker: path geometry, progress, the time-parameterised reference and its lead."""

from __future__ import annotations

import numpy as np
import pytest

from fishaware.config import ConfigError, from_mapping
from fishaware.mission import MissionConfig, MissionTracker, mission_path

TIMES = 0.25 * np.arange(1, 21)


def test_net_transect_is_an_arc_inside_the_net():
    cfg = MissionConfig(
        kind="net_transect",
        pen_centre_m=(3.0, -2.0),
        pen_radius_m=20.0,
        distance_from_net_m=2.5,
        depth_m=7.0,
        start_deg=10.0,
        end_deg=70.0,
    )
    path = mission_path(cfg)
    r = np.hypot(path[:, 0] - 3.0, path[:, 1] + 2.0)
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    print(
        f"arc radius {r.min():.6f}..{r.max():.6f} m, length {length:.3f} m "
        f"(exact {np.deg2rad(60) * 17.5:.3f} m)"
    )
    np.testing.assert_allclose(r, 17.5, atol=1e-9)
    np.testing.assert_allclose(path[:, 2], 7.0)
    assert abs(length - np.deg2rad(60.0) * 17.5) < 1e-3
    a = np.degrees(np.arctan2(path[[0, -1], 1] + 2.0, path[[0, -1], 0] - 3.0))
    np.testing.assert_allclose(a, [10.0, 70.0], atol=1e-9)


def test_lawnmower_alternates_direction_and_joins_legs_vertically():
    cfg = MissionConfig(
        kind="lawnmower",
        pen_radius_m=10.0,
        distance_from_net_m=1.0,
        start_deg=0.0,
        end_deg=30.0,
        lawnmower_depths_m=(3.0, 5.0, 7.0),
    )
    path = mission_path(cfg)
    depths = np.unique(np.round(path[:, 2], 6))
    ang = np.degrees(np.arctan2(path[:, 1], path[:, 0]))
    legs = [ang[np.isclose(path[:, 2], d)] for d in (3.0, 5.0, 7.0)]
    print(
        f"{len(path)} samples, depths {depths[[0, -1]]}, leg starts/ends "
        f"{[(round(leg[0], 3), round(leg[-1], 3)) for leg in legs]}"
    )
    assert legs[0][0] == pytest.approx(0.0) and legs[0][-1] == pytest.approx(30.0)
    assert legs[1][0] == pytest.approx(30.0) and legs[1][-1] == pytest.approx(0.0)
    assert legs[2][0] == pytest.approx(0.0)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() <= cfg.sample_spacing_m + 1e-9  # no jumps between legs


def test_waypoints_start_at_the_vehicle_and_reference_is_time_consistent():
    cfg = MissionConfig(kind="waypoints", speed_m_s=0.5, waypoints_m=((10.0, 0.0, 5.0),))
    tracker = MissionTracker(cfg, np.array([0.0, 0.0, 5.0]), 0.0)
    assert tracker.length_m == pytest.approx(10.0)
    ref = tracker.reference(np.array([0.0, 0.0, 5.0]), 0.0, TIMES)
    np.testing.assert_allclose(ref.position_m[:, 0], 0.5 * TIMES, atol=1e-9)
    np.testing.assert_allclose(ref.velocity_m_s, np.tile([0.5, 0.0, 0.0], (20, 1)))
    np.testing.assert_allclose(ref.yaw_rad, 0.0)
    # a vehicle exactly on schedule sees the reference advance with time, not with a lead
    ref = tracker.reference(np.array([1.0, 0.0, 5.0]), 2.0, 2.0 + TIMES)
    print(f"on schedule at 2 s: stage-1 reference {ref.position_m[0, 0]:.3f} m (1.125 expected)")
    assert ref.position_m[0, 0] == pytest.approx(1.0 + 0.5 * 0.25)


def test_a_vertical_segment_keeps_the_start_heading_whatever_the_drift_off_the_line():
    cfg = MissionConfig(kind="waypoints", speed_m_s=0.3, waypoints_m=((0.0, 0.0, 7.5),))
    start_yaw = 0.7
    tracker = MissionTracker(cfg, np.array([0.0, 0.0, 5.0]), 0.0, start_yaw_rad=start_yaw)
    # the vehicle a few centimetres off the vertical line, on every side in turn
    for k, (dn, de) in enumerate([(0.02, 0.0), (0.0, -0.03), (-0.01, 0.01), (0.0, 0.04)]):
        ref = tracker.reference(np.array([dn, de, 5.0 + 0.1 * k]), 0.5 * k, 0.5 * k + TIMES)
        np.testing.assert_allclose(ref.yaw_rad, start_yaw)
    # a path end well off to the side still sets the heading toward it
    side = MissionConfig(
        kind="waypoints", speed_m_s=0.3, waypoints_m=((0.0, 0.0, 7.5), (3, 4, 7.5))
    )
    ref = MissionTracker(side, np.array([0.0, 0.0, 5.0]), 0.0, start_yaw_rad=start_yaw).reference(
        np.array([0.0, 0.0, 5.0]), 0.0, TIMES
    )
    assert ref.yaw_rad[0] == pytest.approx(np.arctan2(4.0, 3.0))


def test_lead_is_bounded_for_a_lagging_vehicle_and_progress_never_runs_back():
    cfg = MissionConfig(
        kind="waypoints", speed_m_s=0.5, waypoints_m=((20.0, 0.0, 5.0),), max_lead_m=1.0
    )
    tracker = MissionTracker(cfg, np.array([0.0, 0.0, 5.0]), 0.0)
    tracker.reference(np.array([0.0, 0.0, 5.0]), 0.0, TIMES)
    ref = tracker.reference(np.array([0.2, 0.0, 5.0]), 10.0, 10.0 + TIMES)  # stuck for 10 s
    lead = ref.position_m[0, 0] - 0.5 * 0.25 - 0.2
    print(f"vehicle stuck 10 s: reference leads by {lead:.3f} m (max_lead 1.0 m)")
    assert lead == pytest.approx(1.0, abs=0.06)
    back = tracker.reference(np.array([0.0, 0.0, 5.0]), 10.25, 10.25 + TIMES)
    assert tracker.progress_s_m >= 0.2 - 0.06
    assert back.progress >= ref.progress


def test_speed_scale_slows_the_reference():
    cfg = MissionConfig(kind="waypoints", speed_m_s=0.4, waypoints_m=((10.0, 0.0, 5.0),))
    full = MissionTracker(cfg, np.array([0.0, 0.0, 5.0]), 0.0).reference(
        np.array([0.0, 0.0, 5.0]), 0.0, TIMES, 1.0
    )
    half = MissionTracker(cfg, np.array([0.0, 0.0, 5.0]), 0.0).reference(
        np.array([0.0, 0.0, 5.0]), 0.0, TIMES, 0.5
    )
    np.testing.assert_allclose(half.position_m[:, 0], 0.5 * full.position_m[:, 0], atol=1e-9)
    np.testing.assert_allclose(half.velocity_m_s, 0.5 * full.velocity_m_s, atol=1e-12)


def test_completion_holds_the_end_point():
    cfg = MissionConfig(kind="waypoints", speed_m_s=0.5, waypoints_m=((2.0, 0.0, 5.0),))
    tracker = MissionTracker(cfg, np.array([0.0, 0.0, 5.0]), 0.0)
    ref = tracker.reference(np.array([1.98, 0.0, 5.0]), 4.0, 4.0 + TIMES)
    assert ref.complete and ref.progress == 1.0
    np.testing.assert_allclose(ref.position_m, np.tile([2.0, 0.0, 5.0], (20, 1)), atol=1e-9)
    np.testing.assert_allclose(ref.velocity_m_s, 0.0)


def test_station_keeping_counts_time_within_tolerance():
    cfg = MissionConfig(
        kind="station_keeping",
        station_m=(1.0, 2.0, 6.0),
        station_yaw_deg=90.0,
        duration_s=10.0,
        station_tolerance_m=0.3,
    )
    tracker = MissionTracker(cfg, np.array([5.0, 5.0, 5.0]), 0.0)
    ref = tracker.reference(np.array([5.0, 5.0, 5.0]), 0.0, TIMES)
    np.testing.assert_allclose(ref.position_m, np.tile([1.0, 2.0, 6.0], (20, 1)))
    np.testing.assert_allclose(ref.yaw_rad, np.pi / 2)
    for k in range(1, 9):  # 4 s away, then 4 s at the station
        p = np.array([5.0, 5.0, 5.0]) if k <= 4 else np.array([1.1, 2.0, 6.0])
        tracker.reference(p, float(k), k + TIMES)
    print(f"held {tracker.held_s:.1f} s of {cfg.duration_s:.0f} s, progress {tracker.progress()}")
    assert tracker.held_s == pytest.approx(4.0)
    assert tracker.progress() == pytest.approx(0.4)


def test_hold_keeps_start_position_and_heading():
    tracker = MissionTracker(MissionConfig(kind="hold"), np.array([3.0, 4.0, 2.0]), 0.0, 1.2)
    ref = tracker.reference(np.array([3.5, 4.0, 2.0]), 1.0, 1.0 + TIMES)
    np.testing.assert_allclose(ref.position_m, np.tile([3.0, 4.0, 2.0], (20, 1)))
    np.testing.assert_allclose(ref.yaw_rad, 1.2)


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match=r"mission.max_lead_m: expected a value in"):
        from_mapping(MissionConfig, {"max_lead_m": -1.0}, "m.yaml", "mission")
    with pytest.raises(ValueError, match="waypoints_m"):
        mission_path(MissionConfig(kind="waypoints"))

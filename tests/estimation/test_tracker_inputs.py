"""Bad inputs are refused with counted reasons; lifecycle by time; body length; config."""

import numpy as np
import pytest

from estimation.config import EstimationConfig, TrackerConfig, body_length_from_weight_m
from estimation.forecast import predict
from estimation.kalman import cv_process_noise, cv_transition, kf_predict
from estimation.tracker import FishTracker
from fishaware.config import ConfigError, from_mapping
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import FishObservations, TrackStatus

T = Pose.identity(Frame.WORLD_NED, Frame.CAM_LEFT_OPTICAL)
COV = np.diag([1e-4, 1e-4, 4e-4])


def _obs(t, pos, ids=None, cov=None, bl=None, bl_sigma=None):
    pos = np.atleast_2d(np.asarray(pos, dtype=float))
    n = len(pos)
    return FishObservations(
        t,
        Frame.CAM_LEFT_OPTICAL,
        pos,
        np.tile(COV, (n, 1, 1)) if cov is None else cov,
        np.arange(n) if ids is None else ids,
        np.full(n, np.nan) if bl is None else bl,
        np.full(n, np.nan) if bl_sigma is None else bl_sigma,
    )


def test_bad_frames_and_rows_are_counted_and_the_tracker_keeps_running():
    tr = FishTracker(TrackerConfig())
    tr.step(_obs(1.0, [[0, 0, 2.0], [0.5, 0, 2.0]]), T, 1.0)
    tr.step(_obs(0.9, [[0, 0, 2.0]]), T, 1.1)  # out of order
    tr.step(_obs(1.0, [[0, 0, 2.0]]), T, 1.1)  # duplicate stamp
    tr.step(_obs(5.0, [[0, 0, 2.0]]), T, 1.1)  # from the future
    bad_cov = np.stack([COV, -COV, np.array([[1e-4, 5e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]]), COV])
    rows = [[0, 0, 2.0], [0.5, 0, 2.0], [1.0, 0, 2.0], [np.nan, 0, 2.0]]
    out = tr.step(_obs(1.1, rows, cov=bad_cov), T, 1.1)
    inf_cov = np.tile(COV, (1, 1, 1))
    inf_cov[0, 0, 0] = np.inf
    tr.step(_obs(1.2, [[0, 0, 2.0]], cov=inf_cov), T, 1.2)
    with pytest.raises(ValueError, match="T_world_ned_cam_left_optical"):
        tr.step(_obs(1.3, [[0, 0, 2.0]]), Pose.identity(Frame.WORLD_NED, Frame.BODY_FRD), 1.3)
    print(dict(tr.rejected))
    assert tr.rejected["frame_out_of_order"] == 1
    assert tr.rejected["frame_duplicate"] == 1
    assert tr.rejected["frame_from_future"] == 1
    assert tr.rejected["row_not_finite"] == 1
    assert tr.rejected["row_cov_not_positive_definite"] == 3  # negative, asymmetric, inf
    assert len(out) == 2 and np.all(np.isfinite(out.cov))


def test_lifecycle_goes_by_time_not_frames():
    cfg = TrackerConfig(confirm_after_s=0.3, coast_after_s=0.3, delete_after_s=2.0)
    for rate_hz in (5.0, 25.0):
        tr = FishTracker(cfg)
        status_at = {}
        for t in np.arange(0.0, 1.0 + 1e-9, 1.0 / rate_hz):
            out = tr.step(_obs(float(t), [[0.3 * t, 0, 2.0]]), T, float(t))
            status_at[round(float(t), 2)] = int(out.status[0])
        assert status_at[0.2] == TrackStatus.TENTATIVE
        assert status_at[0.4] == TrackStatus.CONFIRMED
        assert int(tr.tracks_at(1.2).status[0]) == TrackStatus.CONFIRMED
        assert int(tr.tracks_at(1.4).status[0]) == TrackStatus.COASTING
        assert len(tr.tracks_at(2.9)) == 1
        assert len(tr.tracks_at(3.1)) == 0
        out = tr.step(FishObservations.empty(3.1), T, 3.1)
        assert len(out) == 0 and tr.deleted["coasting_timeout"] == 1
    # A fix seen once is deleted after the tentative timeout, whatever the frame rate.
    tr = FishTracker(cfg)
    tr.step(_obs(0.0, [[0, 0, 2.0]]), T, 0.0)
    assert len(tr.tracks_at(cfg.tentative_timeout_s - 0.01)) == 1
    assert len(tr.tracks_at(cfg.tentative_timeout_s + 0.01)) == 0


def test_body_length_prior_and_refinement():
    cfg = TrackerConfig()
    prior = body_length_from_weight_m(1084.0, 1.27)
    print(f"prior body length for 1084 g at K = 1.27: {prior:.4f} m")
    assert prior == pytest.approx(0.44, abs=0.002)
    assert cfg.body_length_prior_m == pytest.approx(prior)
    rng = np.random.default_rng(8)
    tr = FishTracker(cfg)
    out = tr.step(_obs(0.0, [[0, 0, 2.0]]), T, 0.0)
    assert out.body_length_m[0] == pytest.approx(prior)
    assert out.body_length_sigma_m[0] == pytest.approx(cfg.body_length_prior_sigma_m)
    true_bl = 0.55
    for k in range(1, 60):
        m = true_bl + rng.normal(0, 0.05)
        out = tr.step(_obs(0.1 * k, [[0, 0, 2.0]], bl=[m], bl_sigma=[0.05]), T, 0.1 * k)
    err = abs(out.body_length_m[0] - true_bl)
    print(f"refined body length {out.body_length_m[0]:.3f} +- {out.body_length_sigma_m[0]:.3f} m")
    assert err < 0.03
    assert out.body_length_sigma_m[0] == pytest.approx(cfg.body_length_sigma_floor_m)
    out = tr.step(_obs(6.0, [[0, 0, 2.0]], bl=[9.0], bl_sigma=[0.05]), T, 6.0)
    assert tr.rejected["row_body_length_out_of_range"] == 1
    assert abs(out.body_length_m[0] - true_bl) < 0.03


def test_predict_matches_kalman_prediction_at_every_horizon_stage():
    rng = np.random.default_rng(9)
    tr = FishTracker(TrackerConfig(model="cv"))
    for k in range(10):
        pos = rng.normal(0, 0.01, (3, 3)) + np.array([[0, 0, 2.0], [1, 0, 2.0], [0, 1, 3.0]])
        tracks = tr.step(_obs(0.1 * k, pos + 0.05 * k), T, 0.1 * k)
    times = tracks.stamp_s + np.linspace(0.0, 3.0, 16)
    fc = predict(tracks, times)
    assert fc.position_m.shape == (3, 16, 3) and fc.cov_m2.shape == (3, 16, 3, 3)
    x = np.concatenate([tracks.position_m, tracks.velocity_m_s], axis=1)
    worst = 0.0
    for h, t in enumerate(times):
        dt = t - tracks.stamp_s
        xp, Pp = kf_predict(
            x, tracks.cov, cv_transition(dt), cv_process_noise(dt, tracks.accel_noise_m_s2)
        )
        worst = max(worst, float(np.max(np.abs(fc.position_m[:, h] - xp[:, :3]))))
        worst = max(worst, float(np.max(np.abs(fc.cov_m2[:, h] - Pp[:, :3, :3]))))
    print(f"predict vs stepwise kf_predict: max abs difference {worst:.1e}")
    assert worst < 1e-12
    assert np.all(np.diff(np.trace(fc.cov_m2, axis1=2, axis2=3), axis=1) > 0)
    only = predict(tracks, times, statuses=[TrackStatus.TENTATIVE])
    assert len(only) == int(np.sum(tracks.status == TrackStatus.TENTATIVE))
    with pytest.raises(ValueError, match="times_s"):
        predict(tracks, [tracks.stamp_s - 1.0])


def test_config_errors_name_the_key():
    cfg = from_mapping(EstimationConfig, {"tracker": {"model": "cv", "gate_probability": 0.99}})
    assert cfg.tracker.model == "cv"
    with pytest.raises(ConfigError, match=r"tracker\.accel_noise_m_s2.*\(0\.0, 50\.0\]"):
        from_mapping(EstimationConfig, {"tracker": {"accel_noise_m_s2": 0.0}}, "x.yaml")
    with pytest.raises(ConfigError, match=r"tracker\.model"):
        from_mapping(EstimationConfig, {"tracker": {"model": "kalman"}}, "x.yaml")
    with pytest.raises(ConfigError, match="delete_after_s"):
        from_mapping(EstimationConfig, {"tracker": {"delete_after_s": 0.1}}, "x.yaml")
    with pytest.raises(ConfigError, match=r"pose_history\.duration_s"):
        from_mapping(EstimationConfig, {"pose_history": {"duration_s": -1}}, "x.yaml")


def test_shipped_default_config_has_the_estimation_defaults():
    from pathlib import Path

    from fishaware.config import load

    path = Path(__file__).resolve().parents[2] / "fishaware" / "config" / "default.yaml"
    assert load(EstimationConfig, path, "estimation") == EstimationConfig()

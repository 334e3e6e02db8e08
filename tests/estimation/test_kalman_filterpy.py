"""The batched filter against filterpy's KalmanFilter, and covariance stays SPD."""

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation.config import TrackerConfig
from estimation.kalman import H_POSITION, cv_process_noise, cv_transition, kf_predict, kf_update
from estimation.tracker import FishTracker
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import FishObservations


def _random_spd(rng, n, scale):
    A = rng.normal(size=(n, 3, 3)) * scale
    return A @ np.swapaxes(A, 1, 2) + 1e-4 * scale**2 * np.eye(3)


def _filterpy_cv(x0, P0):
    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.x = x0.copy()
    kf.P = P0.copy()
    kf.H = H_POSITION.copy()
    return kf


def test_process_noise_matches_filterpy_per_axis():
    for dt, q in [(0.04, 0.1), (0.1, 1.5), (1.3, 0.7)]:
        Q = cv_process_noise(dt, q)
        ref = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=q * q)
        for axis in range(3):
            idx = np.ix_([axis, axis + 3], [axis, axis + 3])
            np.testing.assert_allclose(Q[idx], ref, rtol=0, atol=1e-15)


def test_batched_filter_equals_filterpy_to_1e9():
    rng = np.random.default_rng(3)
    n, steps = 25, 60
    x = rng.normal(size=(n, 6))
    P = np.stack([np.diag(rng.uniform(0.01, 1.0, 6)) for _ in range(n)])
    refs = [_filterpy_cv(x[i], P[i]) for i in range(n)]
    worst_x = worst_P = 0.0
    for _ in range(steps):
        dt = float(rng.uniform(0.02, 0.5))
        F, Q = cv_transition(dt), cv_process_noise(dt, 0.8)
        x, P = kf_predict(x, P, F, Q)
        z = x[:, :3] + rng.normal(0, 0.05, (n, 3))
        R = _random_spd(rng, n, 0.03)
        x, P, _, _ = kf_update(x, P, z, R)
        for i, kf in enumerate(refs):
            kf.predict(F=F, Q=Q)
            kf.update(z[i], R=R[i])
            worst_x = max(worst_x, float(np.max(np.abs(kf.x - x[i]))))
            worst_P = max(worst_P, float(np.max(np.abs(kf.P - P[i]))))
    print(f"max |x - filterpy| = {worst_x:.2e}, max |P - filterpy| = {worst_P:.2e}")
    assert worst_x < 1e-9
    assert worst_P < 1e-9


def test_cv_tracker_equals_filterpy_on_one_fish():
    """The whole tracker path (world transform, association, update) for one fish."""
    rng = np.random.default_rng(4)
    cfg = TrackerConfig(model="cv", initial_velocity_sigma_m_s=0.5)
    tracker = FishTracker(cfg)
    T = Pose.identity(Frame.WORLD_NED, Frame.CAM_LEFT_OPTICAL)
    kf = None
    t, p = 0.0, np.array([0.1, -0.2, 2.0])
    worst, dt = 0.0, 0.0
    for _ in range(40):
        R = _random_spd(rng, 1, 0.01)[0]
        z = p + rng.multivariate_normal(np.zeros(3), R)
        obs = FishObservations(
            t, Frame.CAM_LEFT_OPTICAL, z[None], R[None], np.array([7]), [np.nan], [np.nan]
        )
        out = tracker.step(obs, T, t)
        if kf is None:
            P0 = np.zeros((6, 6))
            P0[:3, :3] = R
            P0[3:, 3:] = 0.25 * np.eye(3)
            kf = _filterpy_cv(np.concatenate([z, np.zeros(3)]), P0)
        else:
            F, Q = cv_transition(dt), cv_process_noise(dt, cfg.accel_noise_m_s2)
            kf.predict(F=F, Q=Q)
            kf.update(z, R=R)
        assert len(out) == 1
        worst = max(worst, float(np.max(np.abs(out.cov[0] - kf.P))))
        worst = max(worst, float(np.max(np.abs(out.position_m[0] - kf.x[:3]))))
        dt = float(rng.uniform(0.05, 0.3))
        t += dt
        p = p + np.array([0.3, 0.1, 0.0]) * dt
    print(f"tracker vs filterpy: max abs difference {worst:.2e}")
    assert worst < 1e-9


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    scale=st.floats(1e-4, 10.0),
    q=st.floats(1e-3, 20.0),
    dt_log=st.floats(-4.0, 1.0),
)
def test_covariance_stays_symmetric_positive_definite(seed, scale, q, dt_log):
    rng = np.random.default_rng(seed)
    n = 8
    x = np.zeros((n, 6))
    P = np.tile(np.eye(6), (n, 1, 1))
    for _ in range(30):
        dt = 10.0**dt_log * rng.uniform(0.5, 1.5)
        x, P = kf_predict(x, P, cv_transition(dt), cv_process_noise(dt, q))
        R = _random_spd(rng, n, scale)
        x, P, _, _ = kf_update(x, P, rng.normal(size=(n, 3)), R)
        assert np.max(np.abs(P - np.swapaxes(P, 1, 2))) == 0.0
        assert np.linalg.eigvalsh(P).min() > 0.0

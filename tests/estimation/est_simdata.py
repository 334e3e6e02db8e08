"""Simulated fish trajectories and stereo fixes for the estimation tests (no simulator needed).

The noise follows the perception's stereo model: a fin's pixel position ``(u, v)`` carries
``sigma_px`` of noise and its disparity ``d = f b / Z`` carries ``sigma_d_px``; triangulating the
noisy ``(u, v, d)`` gives the fix, and the first-order propagation of the pixel noise gives its
covariance (sigma_Z ~ Z^2 sigma_d / (f b)), exactly what the perception reports.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from estimation.kalman import cv_process_noise
from estimation.pose_history import PoseHistory
from estimation.tracker import FishTracker
from fishaware.frames import FloatArray, Frame, wrap_angle
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig
from fishaware.types import FishObservations, FishTracks

FOCAL_PX = 1320.0
BASELINE_M = 0.042
CLUTTER_ID0 = 100_000


def stereo_fix(
    p_cam: FloatArray,
    rng: np.random.Generator,
    sigma_px: float = 1.0,
    sigma_d_px: float = 0.4,
    f_px: float = FOCAL_PX,
    b_m: float = BASELINE_M,
) -> tuple[FloatArray, FloatArray]:
    """Noisy fixes (n, 3) and their covariances (n, 3, 3) for true points (n, 3), optical frame."""
    p = np.asarray(p_cam, dtype=float).reshape(-1, 3)
    Z = p[:, 2]
    u = f_px * p[:, 0] / Z + rng.normal(0.0, sigma_px, len(p))
    v = f_px * p[:, 1] / Z + rng.normal(0.0, sigma_px, len(p))
    d = f_px * b_m / Z + rng.normal(0.0, sigma_d_px, len(p))
    d = np.maximum(d, 0.5)
    meas = np.stack([u * b_m / d, v * b_m / d, f_px * b_m / d], axis=1)
    J = np.zeros((len(p), 3, 3))
    J[:, 0, 0] = J[:, 1, 1] = b_m / d
    J[:, 0, 2] = -u * b_m / d**2
    J[:, 1, 2] = -v * b_m / d**2
    J[:, 2, 2] = -f_px * b_m / d**2
    D = np.diag([sigma_px**2, sigma_px**2, sigma_d_px**2])
    return meas, J @ D @ np.swapaxes(J, 1, 2)


@dataclass
class Truth:
    """Ground truth: times (K,), positions and velocities (N, K, 3) in world NED."""

    times_s: FloatArray
    position_m: FloatArray
    velocity_m_s: FloatArray
    body_length_m: FloatArray = field(default_factory=lambda: np.zeros(0))


def camera_pose(
    position_m: tuple[float, float, float] = (0.0, 0.0, 5.0), yaw_rad: float = 0.0
) -> Pose:
    """T_world_cam of the default rig on a level vehicle at ``position_m`` with ``yaw_rad``."""
    T_world_body = Pose.from_rpy(0.0, 0.0, yaw_rad, position_m, Frame.WORLD_NED, Frame.BODY_FRD)
    return T_world_body @ StereoRigConfig().T_body_cam()


def straight_swimmers(
    n: int,
    duration_s: float,
    dt_s: float,
    accel_noise_m_s2: float,
    rng: np.random.Generator,
    origin_m: tuple[float, float, float] = (0.0, 0.0, 5.0),
) -> Truth:
    """Fish crossing in front of a north-looking camera, each in its own lane.

    Exact discrete samples of the white-acceleration model the filter assumes (so that NEES
    tests a consistent filter), lanes 0.25 m apart in depth and range.
    """
    K = round(duration_s / dt_s) + 1
    t = np.arange(K) * dt_s
    Q = cv_process_noise(dt_s, accel_noise_m_s2)
    L = np.linalg.cholesky(Q + 1e-15 * np.eye(6))
    x = np.zeros((n, 6))
    o = np.asarray(origin_m)
    lane = np.arange(n)
    x[:, 0] = o[0] + 1.4 + 0.3 * (lane % 6)  # range ahead of the camera
    x[:, 2] = o[2] - 0.6 + 0.25 * (lane // 6 % 6)  # depth
    direction = np.where(lane % 2 == 0, 1.0, -1.0)
    speed = rng.uniform(0.2, 0.4, n)
    x[:, 1] = o[1] - direction * 0.9 + rng.uniform(-0.2, 0.2, n)
    x[:, 4] = direction * speed
    x[:, 3] = rng.normal(0.0, 0.03, n)
    x[:, 5] = rng.normal(0.0, 0.03, n)
    F = np.eye(6)
    F[:3, 3:] = dt_s * np.eye(3)
    states = np.zeros((n, K, 6))
    for k in range(K):
        states[:, k] = x
        x = x @ F.T + rng.standard_normal((n, 6)) @ L.T
    bl = rng.normal(0.44, 0.05, n)
    return Truth(t, states[..., :3], states[..., 3:], bl)


def turning_fish(
    n: int,
    duration_s: float,
    dt_s: float,
    rng: np.random.Generator,
    origin_m: tuple[float, float, float] = (0.0, 0.0, 5.0),
) -> Truth:
    """Fish cruising at 0.4-0.6 m/s that alternate straight runs and sharp horizontal turns.

    Each fish swims straight for 0.8-1.5 s, then turns at 2.0-3.5 rad/s (a salmon turning
    away); a fish that strayed more than 0.3 m from its patch turns back towards it, otherwise
    it turns 50-110 deg either way. Patches: 4 bearings 1.5 m apart x depth layers 0.4 m apart,
    1.6 m ahead of the camera, so fish in different patches never meet.
    """
    K = round(duration_s / dt_s) + 1
    t = np.arange(K) * dt_s
    o = np.asarray(origin_m)
    pos = np.zeros((n, K, 3))
    vel = np.zeros((n, K, 3))
    for i in range(n):
        centre = o + np.array([1.6, -2.25 + 1.5 * (i % 4), -0.6 + 0.4 * (i // 4)])
        p = centre.copy()
        heading = rng.uniform(-np.pi, np.pi)
        speed = rng.uniform(0.4, 0.6)
        rate, remaining = 0.0, rng.uniform(0.8, 1.5)
        for k in range(K):
            v = speed * np.array([np.cos(heading), np.sin(heading), 0.0])
            pos[i, k], vel[i, k] = p, v
            remaining -= dt_s
            if remaining <= 0.0:
                if rate != 0.0:
                    rate, remaining = 0.0, rng.uniform(0.8, 1.5)
                else:
                    to_c = centre[:2] - p[:2]
                    if np.hypot(*to_c) > 0.3:
                        turn = float(wrap_angle(np.arctan2(to_c[1], to_c[0]) - heading))
                    else:
                        turn = rng.choice([-1.0, 1.0]) * np.deg2rad(rng.uniform(50.0, 110.0))
                    rate = np.sign(turn) * rng.uniform(2.0, 3.5) if turn != 0.0 else 2.5
                    remaining = max(abs(turn) / abs(rate), dt_s)
            if rate != 0.0:  # exact integration of a constant-rate arc over the step
                h1 = heading + rate * dt_s
                p = p + speed / rate * np.array(
                    [np.sin(h1) - np.sin(heading), -np.cos(h1) + np.cos(heading), 0.0]
                )
                heading = h1
            else:
                p = p + v * dt_s
    return Truth(t, pos, vel, rng.normal(0.44, 0.05, n))


@dataclass
class ObservationModel:
    """How the simulated perception sees the truth.

    Attributes:
        sigma_px: lateral pixel noise, px.
        sigma_d_px: disparity noise, px.
        false_positive_rate: expected clutter fixes per frame (Poisson).
        occlusions: (fish, t_start_s, t_end_s) windows in which the fish is not seen.
        id_swaps: (t_s, fish_a, fish_b): from t_s on, the 2D tracker's ids of a and b swap.
        size_sigma_m: noise of the perception's body-length estimate, m (NaN: none given).
        detection_probability: chance that a visible fish is detected in a frame.
    """

    sigma_px: float = 1.0
    sigma_d_px: float = 0.4
    false_positive_rate: float = 0.0
    occlusions: list[tuple[int, float, float]] = field(default_factory=list)
    id_swaps: list[tuple[float, int, int]] = field(default_factory=list)
    size_sigma_m: float = 0.04
    detection_probability: float = 1.0


def observe(
    truth: Truth,
    T_world_cam: list[Pose] | Pose,
    model: ObservationModel,
    rng: np.random.Generator,
) -> list[FishObservations]:
    """One ``FishObservations`` per truth time step, from the camera pose at that step."""
    N, K = truth.position_m.shape[:2]
    frames: list[FishObservations] = []
    next_clutter = CLUTTER_ID0
    for k in range(K):
        t = float(truth.times_s[k])
        T = T_world_cam[k] if isinstance(T_world_cam, list) else T_world_cam
        ids2d = np.arange(N)
        for t_swap, a, b in model.id_swaps:
            if t >= t_swap:
                ids2d[[a, b]] = ids2d[[b, a]]
        seen = rng.random(N) < model.detection_probability
        for fish, t0, t1 in model.occlusions:
            if t0 <= t < t1:
                seen[fish] = False
        p_cam = T.inverse().apply(truth.position_m[:, k])
        seen &= p_cam[:, 2] > 0.3
        idx = np.flatnonzero(seen)
        meas, cov = stereo_fix(p_cam[idx], rng, model.sigma_px, model.sigma_d_px)
        n_fp = int(rng.poisson(model.false_positive_rate))
        if n_fp:
            Z = rng.uniform(0.8, 3.5, n_fp)
            xy = rng.uniform(-0.6, 0.6, (n_fp, 2)) * Z[:, None]
            m_fp, c_fp = stereo_fix(np.column_stack([xy, Z]), rng, model.sigma_px, model.sigma_d_px)
            meas = np.vstack([meas, m_fp])
            cov = np.concatenate([cov, c_fp])
        n_fish = len(idx)
        bl = np.full(n_fish + n_fp, np.nan)
        bl_sigma = np.full(n_fish + n_fp, np.nan)
        if np.isfinite(model.size_sigma_m) and len(truth.body_length_m):
            bl[:n_fish] = truth.body_length_m[idx] + rng.normal(0, model.size_sigma_m, n_fish)
            bl_sigma[:n_fish] = model.size_sigma_m
        track_id = np.concatenate(
            [ids2d[idx], np.arange(next_clutter, next_clutter + n_fp)]
        ).astype(np.int64)
        next_clutter += n_fp
        gt = np.concatenate([idx, -np.ones(n_fp, np.int64)]).astype(np.int64)
        frames.append(
            FishObservations(
                t, Frame.CAM_LEFT_OPTICAL, meas, cov, track_id, bl, bl_sigma, gt_fish_id=gt
            )
        )
    return frames


@dataclass
class Run:
    """What a tracker did over a sequence: per-frame tracks and track-to-truth assignments."""

    tracks: list[FishTracks]
    assigned_gt: list[dict[int, int]]
    nis: list[FloatArray]


def run_tracker(
    tracker: FishTracker,
    frames: list[FishObservations],
    poses: list[Pose] | Pose | PoseHistory,
    latency_s: float = 0.0,
) -> Run:
    """Step ``tracker`` through ``frames`` (now = stamp + latency) and record what it did."""
    out = Run([], [], [])
    for k, obs in enumerate(frames):
        pose = poses[k] if isinstance(poses, list) else poses
        tr = tracker.step(obs, pose, obs.stamp_s + latency_s)
        gt = obs.gt_fish_id if obs.gt_fish_id is not None else np.full(len(obs), -1)
        a = tracker.last_assignment
        out.tracks.append(tracker.tracks_at(obs.stamp_s) if latency_s else tr)
        out.assigned_gt.append({int(t): int(gt[r]) for t, r in a})
        out.nis.append(tracker.last_nis.copy())
    return out


def track_owner(run: Run) -> dict[int, int]:
    """Track id -> the ground-truth fish it was most often assigned to (-1 clutter)."""
    votes: dict[int, Counter[int]] = {}
    for frame in run.assigned_gt:
        for t, g in frame.items():
            votes.setdefault(t, Counter())[g] += 1
    return {t: c.most_common(1)[0][0] for t, c in votes.items()}


def nees_per_frame(run: Run, truth: Truth, t_min_s: float) -> tuple[FloatArray, FloatArray]:
    """Ensemble-average 6-dof NEES per frame after ``t_min_s`` and the number of fish in each."""
    owner = track_owner(run)
    means, counts = [], []
    for k, tr in enumerate(run.tracks):
        if truth.times_s[k] < t_min_s:
            continue
        vals = []
        for i, tid in enumerate(tr.track_id):
            g = owner.get(int(tid), -1)
            if g < 0:
                continue
            e = np.concatenate(
                [
                    tr.position_m[i] - truth.position_m[g, k],
                    tr.velocity_m_s[i] - truth.velocity_m_s[g, k],
                ]
            )
            vals.append(float(e @ np.linalg.solve(tr.cov[i], e)))
        if vals:
            means.append(np.mean(vals))
            counts.append(len(vals))
    return np.asarray(means), np.asarray(counts)


def position_rmse(run: Run, truth: Truth, t_min_s: float) -> float:
    """RMS position error of tracks against the fish they follow, after ``t_min_s``, m."""
    owner = track_owner(run)
    sq = []
    for k, tr in enumerate(run.tracks):
        if truth.times_s[k] < t_min_s:
            continue
        for i, tid in enumerate(tr.track_id):
            g = owner.get(int(tid), -1)
            if g >= 0:
                sq.append(float(np.sum((tr.position_m[i] - truth.position_m[g, k]) ** 2)))
    return float(np.sqrt(np.mean(sq)))

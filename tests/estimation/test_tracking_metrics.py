"""sim_tests.tracking_metrics: known answers, then a simulated run through the real tracker."""

import numpy as np
from est_simdata import ObservationModel, camera_pose, observe, straight_swimmers

from estimation.config import TrackerConfig
from estimation.tracker import FishTracker
from fishaware.frames import Frame
from fishaware.types import FishTracks, TrackStatus
from sim_tests.tracking_metrics import TrackingMetricsAccumulator


def _tracks(t, ids, pos, sigma=0.1, status=TrackStatus.CONFIRMED):
    n = len(ids)
    cov = np.tile(np.eye(6) * sigma**2, (n, 1, 1))
    return FishTracks(
        t,
        Frame.WORLD_NED,
        np.asarray(ids),
        np.asarray(pos, dtype=float),
        np.zeros((n, 3)),
        cov,
        np.full(n, 0.44),
        np.full(n, 0.05),
        np.full(n, int(status)),
        np.zeros(n),
    )


def test_known_answers():
    acc = TrackingMetricsAccumulator(match_distance_m=0.3)
    gt_ids = np.array([0, 1])
    gt = np.array([[0.0, 0.0, 2.0], [2.0, 0.0, 2.0]])
    # t=0: both matched with errors 0.1 m and 0.2 m; track 9 is far from every fish.
    offset = np.array([[0.1, 0, 0], [0, 0.2, 0]])
    pos0 = np.vstack([gt + offset, [[9.0, 9.0, 9.0]]])
    acc.add(_tracks(0.0, [5, 6, 9], pos0), gt_ids, gt)
    # t=1: fish 0 now matched to track 7 (one id switch); tentative track 8 is ignored.
    acc.add(_tracks(1.0, [7, 6], gt), gt_ids, gt)
    acc.add(_tracks(1.0, [8], gt[:1], status=TrackStatus.TENTATIVE), gt_ids[:1], gt[:1])
    r = acc.result()
    print(r.as_dict())
    expected_rmse = np.sqrt((0.1**2 + 0.2**2 + 0 + 0) / 4)
    assert abs(r.position_rmse_m - expected_rmse) < 1e-12
    assert r.id_switches == 1
    assert r.false_tracks == 1  # track 9
    # NEES with sigma 0.1: (1 + 4 + 0 + 0) / 4
    assert abs(r.nees_mean - 1.25) < 1e-12
    assert r.id_persistence == 0.5  # fish 0 had tracks 5 and 7
    assert set(r.as_dict()) >= {
        "tracking.position_rmse_m",
        "tracking.id_switches",
        "tracking.false_tracks",
        "tracking.nees_mean",
    }


def test_metrics_on_a_simulated_run():
    rng = np.random.default_rng(31)
    truth = straight_swimmers(20, 6.0, 0.1, 0.05, rng)
    occl = [(i, 2.0 + 0.1 * i, 3.0 + 0.1 * i) for i in range(0, 20, 4)]
    frames = observe(
        truth, camera_pose(), ObservationModel(false_positive_rate=0.3, occlusions=occl), rng
    )
    tracker = FishTracker(TrackerConfig())
    acc = TrackingMetricsAccumulator()
    for k, obs in enumerate(frames):
        tracks = tracker.step(obs, camera_pose(), obs.stamp_s)
        acc.add(tracks, np.arange(20), truth.position_m[:, k])
    r = acc.result()
    print(r.as_dict())
    assert r.position_rmse_m < 0.05
    assert r.id_switches <= 1
    assert r.false_tracks <= 1
    assert 1.0 < r.nees_mean < 6.0  # 3 dof; coasting and turning-mode mixing make it approximate
    assert r.id_persistence >= 0.95
    assert r.matched_fraction > 0.9

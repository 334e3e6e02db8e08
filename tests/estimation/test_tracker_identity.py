"""Identity through occlusions and crossings with swapped 2D ids; clutter tracks die in time."""

import numpy as np
import pytest
from est_simdata import (
    ObservationModel,
    camera_pose,
    observe,
    run_tracker,
    straight_swimmers,
    track_owner,
)

from estimation.config import TrackerConfig
from estimation.tracker import FishTracker
from fishaware.types import TrackStatus

DT_S = 0.1
FP_RATE = 0.3  # clutter fixes per frame


def _crossings(truth, occlusions):
    """(t, a, b) for neighbouring lanes swimming opposite ways: when they pass in the image.

    The 2D tracker swaps the ids of two fish whose boxes overlap, so a swap needs both fish in
    view; a crossing during either fish's occlusion swaps nothing.
    """
    hidden = {(i, t0 - 0.2, t1 + 0.2) for i, t0, t1 in occlusions}
    swaps = []
    for a in range(0, truth.position_m.shape[0] - 1, 2):
        b = a + 1
        east = truth.position_m[a, :, 1] - truth.position_m[b, :, 1]
        k = np.flatnonzero(np.diff(np.sign(east)) != 0)
        if len(k):
            t = float(truth.times_s[k[0] + 1])
            if not any(i in (a, b) and t0 <= t <= t1 for i, t0, t1 in hidden):
                swaps.append((t, a, b))
    return swaps


@pytest.fixture(scope="module")
def scenario():
    rng = np.random.default_rng(21)
    truth = straight_swimmers(24, 8.0, DT_S, 0.05, rng)
    occl = [(i, float(t0), float(t0) + 1.0) for i, t0 in enumerate(rng.uniform(1.5, 6.0, 24))]
    model = ObservationModel(
        false_positive_rate=FP_RATE,
        occlusions=occl,
        id_swaps=_crossings(truth, occl),
        detection_probability=0.95,
    )
    T = camera_pose()
    frames = observe(truth, T, model, rng)
    tracker = FishTracker(TrackerConfig())
    return truth, model, frames, tracker, run_tracker(tracker, frames, T)


def _identity(run):
    """Per fish: the track it started with, ended with, and frames spent on any other track."""
    seq: dict[int, list[int]] = {}
    for frame in run.assigned_gt:
        for t, g in frame.items():
            if g >= 0:
                seq.setdefault(g, []).append(t)
    out = {}
    for g, tracks in seq.items():
        first, last = tracks[0], tracks[-1]
        out[g] = (first, last, sum(t != first for t in tracks))
    return out


def test_fish_keep_one_track_through_occlusion_and_swapped_ids(scenario):
    """A fish keeps its track if it ends on the track it started with and no other track held
    it for more than 3 frames (0.3 s: a momentary mix-up where two fish cross is tolerated, and
    counted)."""
    truth, model, _frames, _tracker, run = scenario
    ident = _identity(run)
    kept = [g for g, (a, b, other) in ident.items() if a == b and other <= 3]
    momentary = [g for g, (a, b, other) in ident.items() if a == b and 0 < other <= 3]
    n = truth.position_m.shape[0]
    frac = len(kept) / n
    print(
        f"{len(model.id_swaps)} crossings with swapped 2D ids, {len(model.occlusions)} 1 s "
        f"occlusions, {FP_RATE} clutter/frame: {len(kept)}/{n} fish ({100 * frac:.0f}%) kept "
        f"one track ({len(momentary)} with a momentary mix-up); lost: "
        f"{ {g: v for g, v in ident.items() if g not in kept} }"
    )
    assert len(model.id_swaps) >= 6
    assert frac >= 0.95


def test_clutter_tracks_deleted_within_their_timeout(scenario):
    _truth, _model, frames, tracker, run = scenario
    owner = track_owner(run)
    clutter = {t for t, g in owner.items() if g < 0}
    last_assigned: dict[int, float] = {}
    last_reported: dict[int, float] = {}
    confirmed_clutter = set()
    for obs, tracks, frame in zip(frames, run.tracks, run.assigned_gt, strict=True):
        for t in frame:
            last_assigned[t] = obs.stamp_s
        for tid, status in zip(tracks.track_id, tracks.status, strict=True):
            last_reported[int(tid)] = obs.stamp_s
            if int(tid) in clutter and status != TrackStatus.TENTATIVE:
                confirmed_clutter.add(int(tid))
    cfg = tracker.cfg
    lifetimes = np.array([last_reported[t] - last_assigned[t] for t in clutter])
    limit = np.array(
        [cfg.delete_after_s if t in confirmed_clutter else cfg.tentative_timeout_s for t in clutter]
    )
    print(
        f"{len(clutter)} clutter tracks, {len(confirmed_clutter)} ever confirmed; reported at most "
        f"{lifetimes.max():.2f} s after their last fix (tentative timeout "
        f"{cfg.tentative_timeout_s} s)"
    )
    assert len(clutter) >= 0.5 * FP_RATE * len(frames)
    assert np.all(lifetimes <= limit + 1e-9)
    assert len(confirmed_clutter) <= 0.1 * len(clutter) + 1


def test_coasting_track_covariance_grows_and_is_reported(scenario):
    _truth, model, frames, _tracker, run = scenario
    fish, t0, t1 = model.occlusions[0]
    owner = track_owner(run)
    tid = next(t for t, g in owner.items() if g == fish)
    sig, status = [], []
    for obs, tracks in zip(frames, run.tracks, strict=True):
        if t0 <= obs.stamp_s < t1:
            i = np.flatnonzero(tracks.track_id == tid)
            if len(i):
                sig.append(np.sqrt(np.trace(tracks.cov[i[0], :3, :3])))
                status.append(int(tracks.status[i[0]]))
    print(
        f"fish {fish} occluded {t0:.1f}-{t1:.1f} s: position sigma {sig[0]:.3f} -> {sig[-1]:.3f} m"
    )
    assert np.all(np.diff(sig) > 0)
    assert TrackStatus.COASTING in status

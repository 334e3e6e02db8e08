"""ByteTrack 2D multi-object tracking (Zhang et al., ECCV 2022), with time in seconds.

Follows the reference implementation (``yolox/tracker/byte_tracker.py``): detections are split
into high- and low-score sets; tracked and lost tracks are first associated with the high set
(IoU fused with the score, Hungarian, gate ``match_thresh``); tracks still unmatched then take
low-score boxes (gate 0.5), which is what keeps a fin's id through partial occlusion; new
tracks are unconfirmed until matched once more; high boxes left over start tracks when their
score reaches ``new_track_thresh``. Each track is a constant-velocity Kalman filter on
``(cx, cy, aspect, height)``. Unlike the reference, the lost-track buffer and the process noise
are in seconds, so replay at another frame rate or with dropped frames behaves the same.

Written here rather than taken from ``supervision`` (MIT, but a large dependency with its own
``Detections`` type and frame-counted buffers).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from fishaware.config import spec
from fishaware.frames import FloatArray
from fishaware.types import Detections


@dataclass(frozen=True, slots=True)
class ByteTrackConfig:
    """ByteTrack settings (the reference's MOT17 values, buffer in seconds)."""

    track_high_thresh: float = spec(0.5, 0.0, 1.0, "score splitting high from low detections")
    track_low_thresh: float = spec(0.1, 0.0, 1.0, "lowest score used at all")
    new_track_thresh: float = spec(0.6, 0.0, 1.0, "lowest score that starts a track")
    match_thresh: float = spec(0.8, 0.0, 1.0, "first association gate on 1 - IoU x score")
    low_match_thresh: float = spec(0.5, 0.0, 1.0, "second (low-score) association gate, 1 - IoU")
    unconfirmed_match_thresh: float = spec(0.7, 0.0, 1.0, "gate for unconfirmed tracks, 1 - IoU")
    lost_track_buffer_s: float = spec(1.2, 0.0, 60.0, "how long a lost track may come back, s")
    fuse_score: bool = spec(True, doc="multiply IoU by the detection score in the first stage")
    position_noise_per_s: float = spec(
        0.25, 0.0, 10.0, "Kalman process noise of the box centre and height, x height per s^0.5"
    )
    velocity_noise_per_s: float = spec(
        0.8, 0.0, 10.0, "Kalman process noise of the box velocity, x height per s^1.5"
    )

    def __post_init__(self) -> None:
        if not self.track_low_thresh <= self.track_high_thresh:
            raise ValueError(
                f"track_low_thresh: expected <= track_high_thresh={self.track_high_thresh}, "
                f"found {self.track_low_thresh}"
            )


def iou_matrix(a: FloatArray, b: FloatArray) -> FloatArray:
    """(n, m) IoU of xyxy boxes."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return np.asarray(inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-12))


def _xyxy_to_xyah(b: FloatArray) -> FloatArray:
    w, h = b[2] - b[0], max(b[3] - b[1], 1e-6)
    return np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2, w / h, h])


def _xyah_to_xyxy(x: FloatArray) -> FloatArray:
    cx, cy, a, h = x[:4]
    w = a * h
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


@dataclass
class _Track:
    track_id: int
    mean: FloatArray
    cov: FloatArray
    stamp_s: float
    last_seen_s: float
    score: float
    confirmed: bool
    lost: bool = False
    hits: int = 1
    box: FloatArray = field(default_factory=lambda: np.zeros(4))


class ByteTracker:
    """The stateful tracker: ``step(detections) -> detections with track ids``."""

    _H = np.hstack([np.eye(4), np.zeros((4, 4))])

    def __init__(self, cfg: ByteTrackConfig | None = None) -> None:
        self.cfg = cfg or ByteTrackConfig()
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._started = False

    # -- Kalman filter (constant velocity on cx, cy, a, h), time in seconds.
    def _init(self, box: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = _xyxy_to_xyah(box)
        h = z[3]
        mean = np.r_[z, np.zeros(4)]
        std = np.array(
            [2 * 0.05 * h, 2 * 0.05 * h, 1e-2, 2 * 0.05 * h, 10 * h, 10 * h, 1e-5, 10 * h]
        )
        std[4:] *= 1.0 / 160.0 * 25.0  # reference: 10/160 of h per frame at 25 fps, here per s
        return mean, np.diag(std**2)

    def _predict(self, t: _Track, stamp_s: float) -> None:
        dt = max(stamp_s - t.stamp_s, 0.0)
        if dt == 0.0:
            return
        F = np.eye(8)
        F[:4, 4:] = dt * np.eye(4)
        h = max(t.mean[3], 1.0)
        qp = (self.cfg.position_noise_per_s * h) ** 2 * dt
        qv = (self.cfg.velocity_noise_per_s * h) ** 2 * dt
        Q = np.diag([qp, qp, 1e-4 * dt, qp, qv, qv, 1e-10 * dt, qv])
        if t.lost:  # the reference freezes the height velocity of lost tracks
            t.mean[7] = 0.0
        t.mean = F @ t.mean
        t.cov = F @ t.cov @ F.T + Q
        t.stamp_s = stamp_s

    def _update(self, t: _Track, box: FloatArray, score: float, stamp_s: float) -> None:
        z = _xyxy_to_xyah(box)
        h = max(t.mean[3], 1.0)
        r = np.array([0.05 * h, 0.05 * h, 1e-1, 0.05 * h]) ** 2
        S = self._H @ t.cov @ self._H.T + np.diag(r)
        K = np.linalg.solve(S, self._H @ t.cov).T
        t.mean = t.mean + K @ (z - self._H @ t.mean)
        t.cov = t.cov - K @ S @ K.T
        t.last_seen_s = stamp_s
        t.score = score
        t.lost = False
        t.hits += 1
        t.box = box.copy()

    def _boxes(self, tracks: list[_Track]) -> FloatArray:
        return np.array([_xyah_to_xyxy(t.mean) for t in tracks]).reshape(-1, 4)

    @staticmethod
    def _assign(cost: FloatArray, thresh: float) -> list[tuple[int, int]]:
        if cost.size == 0:
            return []
        r, c = linear_sum_assignment(cost)
        return [(int(i), int(j)) for i, j in zip(r, c, strict=True) if cost[i, j] <= thresh]

    def step(self, dets: Detections) -> Detections:
        """Associate one frame's detections; returns them with ``track_id`` (-1: untracked).

        Rows below ``track_low_thresh``, unconfirmed new tracks and unmatched low boxes get -1.
        """
        cfg, now = self.cfg, dets.stamp_s
        boxes, scores = dets.xyxy_px, dets.confidence
        ids = -np.ones(len(dets), np.int64)
        high = np.flatnonzero(scores >= cfg.track_high_thresh)
        low = np.flatnonzero((scores >= cfg.track_low_thresh) & (scores < cfg.track_high_thresh))
        for t in self._tracks:
            self._predict(t, now)
        confirmed = [t for t in self._tracks if t.confirmed]
        unconfirmed = [t for t in self._tracks if not t.confirmed]
        # Stage 1: confirmed (tracked and lost) with high boxes.
        iou = iou_matrix(self._boxes(confirmed), boxes[high])
        cost = 1.0 - (iou * scores[high][None, :] if cfg.fuse_score else iou)
        used_t: set[int] = set()
        used_d: set[int] = set()
        for i, j in self._assign(cost, cfg.match_thresh):
            self._update(confirmed[i], boxes[high[j]], float(scores[high[j]]), now)
            ids[high[j]] = confirmed[i].track_id
            used_t.add(i)
            used_d.add(int(high[j]))
        # Stage 2: still-tracked (not lost) with low boxes.
        rest = [k for k, t in enumerate(confirmed) if k not in used_t and not t.lost]
        iou = iou_matrix(self._boxes([confirmed[k] for k in rest]), boxes[low])
        for i, j in self._assign(1.0 - iou, cfg.low_match_thresh):
            t = confirmed[rest[i]]
            self._update(t, boxes[low[j]], float(scores[low[j]]), now)
            ids[low[j]] = t.track_id
            used_t.add(rest[i])
        for k, t in enumerate(confirmed):
            if k not in used_t:
                t.lost = True
        # Stage 3: unconfirmed tracks with the high boxes left.
        left_high = np.array([d for d in high if int(d) not in used_d], dtype=np.int64)
        iou = iou_matrix(self._boxes(unconfirmed), boxes[left_high])
        cost = 1.0 - (iou * scores[left_high][None, :] if cfg.fuse_score else iou)
        kept_unconfirmed: list[_Track] = []
        matched_u: set[int] = set()
        for i, j in self._assign(cost, cfg.unconfirmed_match_thresh):
            t = unconfirmed[i]
            self._update(t, boxes[left_high[j]], float(scores[left_high[j]]), now)
            t.confirmed = True
            ids[left_high[j]] = t.track_id
            used_d.add(int(left_high[j]))
            matched_u.add(i)
            kept_unconfirmed.append(t)
        # Stage 4: new tracks from confident unmatched high boxes.
        new: list[_Track] = []
        for d in high:
            if int(d) in used_d or scores[d] < cfg.new_track_thresh:
                continue
            mean, cov = self._init(boxes[d])
            t = _Track(self._next_id, mean, cov, now, now, float(scores[d]), not self._started)
            t.box = boxes[d].copy()
            self._next_id += 1
            if t.confirmed:
                ids[d] = t.track_id
            new.append(t)
        self._started = True
        # Drop unmatched unconfirmed tracks and lost tracks past their buffer.
        self._tracks = (
            [t for t in confirmed if not (t.lost and now - t.last_seen_s > cfg.lost_track_buffer_s)]
            + kept_unconfirmed
            + new
        )
        return Detections(
            dets.stamp_s,
            dets.camera,
            dets.xyxy_px,
            dets.confidence,
            dets.class_id,
            ids,
            dets.masks,
            dets.gt_fish_id,
        )

    @property
    def active_track_ids(self) -> list[int]:
        """Ids of confirmed tracks currently seen (not lost)."""
        return [t.track_id for t in self._tracks if t.confirmed and not t.lost]

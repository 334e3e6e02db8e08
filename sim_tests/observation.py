"""Stereo observation model: what an ideal fin detector on the paper's rig would report.

Each fish's caudal fin (``sim_tests.fish_geometry``) is projected through an ideal pinhole rig
(``fishaware.rig.StereoRigConfig``: shared ``K``, ``T_body_cam``, right camera ``baseline_m``
along left +x) into both images. The fin box is the image bounding box of the fin's swept volume:
the plate ``FIN_LENGTH_BL`` long and ``FIN_HEIGHT_BL`` tall, widened sideways by the tail beat
(``FIN_BEAT_BL`` wide), so a fin seen from behind still has a width. Then, per image:

- detection probability ``p_detect_max * 2 ** -((range / visibility_m) ** 2)``: half of the
  best rate at the visibility distance (turbid water: small ``visibility_m``); boxes smaller
  than ``min_box_px`` are never detected;
- occlusion: a fin whose box is covered more than ``occlusion_fraction`` by the body box of a
  nearer fish (its largest single overlap) is not reported;
- pixel jitter: Gaussian noise of ``jitter_px`` on each box edge;
- false positives: a Poisson number (mean ``false_positives_per_image``) of clutter boxes with
  ``gt_fish_id = -1`` and lower confidence.

The ground truth (fish id and 3D fin position of every fin in the left camera's view) rides
alongside for evaluation only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fishaware.config import spec
from fishaware.frames import FloatArray, Frame
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig
from fishaware.types import Detections, IntArray
from sim_tests.fish_geometry import (
    BODY_HEIGHT_BL,
    BODY_WIDTH_BL,
    FIN_HEIGHT_BL,
    FIN_LENGTH_BL,
    caudal_fin_centre,
)

FIN_BEAT_BL = 0.08
"""Lateral width swept by the beating caudal fin, body lengths."""


@dataclass(frozen=True, slots=True)
class ObservationConfig:
    """Detector behaviour of the simulated camera."""

    visibility_m: float = spec(6.0, 0.1, 100.0, "range at which detection halves (turbidity), m")
    p_detect_max: float = spec(0.95, 0.0, 1.0, "detection probability of a close, clear fin")
    max_range_m: float = spec(15.0, 0.5, 200.0, "fins farther than this are never detected, m")
    min_range_m: float = spec(0.15, 0.01, 10.0, "fins closer than this are out of focus, m")
    min_box_px: float = spec(6.0, 0.0, 200.0, "boxes with a smaller height are never detected, px")
    jitter_px: float = spec(1.5, 0.0, 50.0, "standard deviation of each box edge, px")
    occlusion_fraction: float = spec(
        0.5, 0.0, 1.01, "fin hidden when a nearer body covers more than this of its box"
    )
    false_positives_per_image: float = spec(0.05, 0.0, 50.0, "mean clutter boxes per image")
    confidence_sd: float = spec(0.05, 0.0, 1.0, "spread of detector confidence")


@dataclass(frozen=True, slots=True)
class SimStereoDetections:
    """Detections in both images of one stereo frame plus the ground truth behind them.

    Attributes:
        stamp_s: image stamp, s.
        left: detections in the left image (``gt_fish_id`` set; -1 for clutter).
        right: detections in the right image.
        gt_fish_id: (k,) ids of every fish whose fin is inside the left image and range.
        gt_fin_world_m: (k, 3) their fin centres, world NED, m.
        gt_fin_cam_m: (k, 3) the same in the left camera's optical frame, m.
    """

    stamp_s: float
    left: Detections
    right: Detections
    gt_fish_id: IntArray
    gt_fin_world_m: FloatArray
    gt_fin_cam_m: FloatArray


def project(K: FloatArray, points_cam_m: FloatArray) -> FloatArray:
    """Pinhole projection of optical-frame points (..., 3) to pixels (..., 2)."""
    p = np.asarray(points_cam_m, dtype=float)
    z = p[..., 2:3]
    uv: FloatArray = p[..., :2] / z * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    return uv


def _box_corners(
    centre_m: FloatArray,
    direction: FloatArray,
    length_m: FloatArray,
    width_m: FloatArray,
    height_m: FloatArray,
) -> FloatArray:
    """Eight corners (n, 8, 3) of boxes aligned with ``direction`` (horizontal side, vertical)."""
    d = direction
    side = np.stack([-d[:, 1], d[:, 0], np.zeros(len(d))], axis=1)
    sn = np.linalg.norm(side, axis=1, keepdims=True)
    side = np.where(sn > 1e-6, side / np.maximum(sn, 1e-9), np.array([0.0, 1.0, 0.0]))
    up = np.cross(d, side)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    half = np.stack([0.5 * length_m, 0.5 * width_m, 0.5 * height_m], axis=1)  # (n, 3)
    axes = np.stack([d, side, up], axis=1)  # (n, 3 axes, 3 coords)
    offs = np.einsum("ka,na,nac->nkc", signs, half, axes)
    corners: FloatArray = centre_m[:, None, :] + offs
    return corners


class StereoObservationModel:
    """Turns the school's state into left/right ``Detections`` for a vehicle pose.

    Args:
        rig: the ideal stereo rig and its mount on the vehicle.
        cfg: detector behaviour.
        rng: seeded generator for misses, jitter and clutter.
    """

    def __init__(self, rig: StereoRigConfig, cfg: ObservationConfig, rng: np.random.Generator):
        self.rig = rig
        self.cfg = cfg
        self.rng = rng
        self.K = rig.K
        self.T_body_cam = rig.T_body_cam()
        self.T_left_right = rig.T_left_right()

    def detection_probability(self, range_m: FloatArray) -> FloatArray:
        """Per-image detection probability of an unoccluded fin at ``range_m`` (k,)."""
        r = np.asarray(range_m, dtype=float)
        p = self.cfg.p_detect_max * np.exp2(-((r / self.cfg.visibility_m) ** 2))
        return np.where((r <= self.cfg.max_range_m) & (r >= self.cfg.min_range_m), p, 0.0)

    def observe(
        self,
        stamp_s: float,
        T_world_body: Pose,
        centre_m: FloatArray,
        direction: FloatArray,
        body_length_m: FloatArray,
        fish_id: IntArray,
    ) -> SimStereoDetections:
        """Detections of the given fish in both images at ``stamp_s``.

        Args:
            stamp_s: image stamp, s.
            T_world_body: vehicle pose (WORLD_NED <- BODY_FRD) at the stamp.
            centre_m: (n, 3) fish body centres, world NED, m.
            direction: (n, 3) unit swimming directions, world NED.
            body_length_m: (n,) body lengths, m.
            fish_id: (n,) ids.
        """
        T_world_left = T_world_body @ self.T_body_cam
        T_world_right = T_world_left @ self.T_left_right
        fin_w = caudal_fin_centre(centre_m, direction, body_length_m)
        fin_left = T_world_left.inverse().apply(fin_w) if len(fin_w) else np.zeros((0, 3))
        in_view = self._in_image(fin_left)
        # Only fish whose body can reach into the view volume matter (as fins or occluders).
        L = np.asarray(body_length_m, dtype=float)
        body_left = T_world_left.inverse().apply(centre_m) if len(L) else np.zeros((0, 3))
        reach = float(L.max()) + self.rig.baseline_m if len(L) else 0.0
        near = np.flatnonzero(
            (body_left[:, 2] > -reach)
            & (np.linalg.norm(body_left, axis=1) <= self.cfg.max_range_m + reach)
        )
        sub = (centre_m[near], direction[near], L[near], np.asarray(fish_id)[near])
        dets = []
        for T_world_cam, cam in (
            (T_world_left, Frame.CAM_LEFT_OPTICAL),
            (T_world_right, Frame.CAM_RIGHT_OPTICAL),
        ):
            dets.append(self._one_image(stamp_s, T_world_cam, cam, *sub))
        return SimStereoDetections(
            stamp_s,
            dets[0],
            dets[1],
            np.asarray(fish_id, dtype=np.int64)[in_view],
            fin_w[in_view],
            fin_left[in_view],
        )

    def _in_image(self, pts_cam: FloatArray) -> np.ndarray:
        z = pts_cam[:, 2]
        ok = (z > self.cfg.min_range_m) & (np.linalg.norm(pts_cam, axis=1) <= self.cfg.max_range_m)
        uv = np.full((len(pts_cam), 2), -1.0)
        uv[ok] = project(self.K, pts_cam[ok])
        W, H = self.rig.image_width_px, self.rig.image_height_px
        inside: np.ndarray = (
            ok & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
        )
        return inside

    def fin_boxes(
        self,
        T_world_cam: Pose,
        centre_m: FloatArray,
        direction: FloatArray,
        body_length_m: FloatArray,
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Noise-free fin boxes (n, 4) in one camera, fin ranges (n,), and which are valid (n,).

        A box is valid when all its corners are in front of the camera and its centre falls
        inside the image; it is clipped to the image.
        """
        L = np.asarray(body_length_m, dtype=float)
        fin_w = caudal_fin_centre(centre_m, direction, L)
        corners = _box_corners(
            fin_w, direction, FIN_LENGTH_BL * L, FIN_BEAT_BL * L, FIN_HEIGHT_BL * L
        )
        T_cam_world = T_world_cam.inverse()
        c_cam = T_cam_world.apply(corners.reshape(-1, 3)).reshape(-1, 8, 3)
        fin_cam = T_cam_world.apply(fin_w)
        rng_m = np.linalg.norm(fin_cam, axis=1)
        front = np.all(c_cam[:, :, 2] > 1e-3, axis=1)
        boxes = np.zeros((len(L), 4))
        if np.any(front):
            uv = project(self.K, c_cam[front])
            boxes[front] = np.concatenate([uv.min(axis=1), uv.max(axis=1)], axis=1)
        W, H = self.rig.image_width_px, self.rig.image_height_px
        cx, cy = 0.5 * (boxes[:, 0] + boxes[:, 2]), 0.5 * (boxes[:, 1] + boxes[:, 3])
        valid = front & (cx >= 0) & (cx < W) & (cy >= 0) & (cy < H)
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0.0, W - 1.0)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0.0, H - 1.0)
        return boxes, rng_m, valid

    def _one_image(
        self,
        stamp_s: float,
        T_world_cam: Pose,
        camera: Frame,
        centre_m: FloatArray,
        direction: FloatArray,
        body_length_m: FloatArray,
        fish_id: IntArray,
    ) -> Detections:
        cfg = self.cfg
        boxes, rng_m, valid = self.fin_boxes(T_world_cam, centre_m, direction, body_length_m)
        valid &= (rng_m <= cfg.max_range_m) & (rng_m >= cfg.min_range_m)
        valid &= (boxes[:, 3] - boxes[:, 1]) >= cfg.min_box_px
        cand = np.flatnonzero(valid)
        if len(cand) and cfg.occlusion_fraction <= 1.0:
            cand = cand[
                ~self._occluded(T_world_cam, cand, boxes, centre_m, direction, body_length_m)
            ]
        p = self.detection_probability(rng_m[cand])
        hit = self.rng.random(len(cand)) < p
        idx = cand[hit]
        xyxy = boxes[idx] + self.rng.normal(0.0, cfg.jitter_px, (len(idx), 4))
        xyxy = np.concatenate(
            [np.minimum(xyxy[:, :2], xyxy[:, 2:]), np.maximum(xyxy[:, :2], xyxy[:, 2:])], axis=1
        )
        conf = np.clip(
            0.45
            + 0.5 * p[hit] / max(cfg.p_detect_max, 1e-9)
            + self.rng.normal(0.0, cfg.confidence_sd, len(idx)),
            0.05,
            1.0,
        )
        gt = np.asarray(fish_id, dtype=np.int64)[idx]
        n_fp = int(self.rng.poisson(cfg.false_positives_per_image))
        if n_fp:
            W, H = self.rig.image_width_px, self.rig.image_height_px
            size = self.rng.uniform(15.0, 80.0, (n_fp, 2))
            x1 = self.rng.uniform(0.0, W - size[:, 0])
            y1 = self.rng.uniform(0.0, H - size[:, 1])
            fp = np.stack([x1, y1, x1 + size[:, 0], y1 + size[:, 1]], axis=1)
            xyxy = np.concatenate([xyxy, fp])
            conf = np.concatenate([conf, self.rng.uniform(0.25, 0.5, n_fp)])
            gt = np.concatenate([gt, np.full(n_fp, -1, np.int64)])
        m = len(xyxy)
        return Detections(
            stamp_s,
            camera,
            xyxy,
            conf,
            np.zeros(m, np.int64),
            np.full(m, -1, np.int64),
            None,
            gt,
        )

    def _occluded(
        self,
        T_world_cam: Pose,
        cand: IntArray,
        fin_boxes: FloatArray,
        centre_m: FloatArray,
        direction: FloatArray,
        body_length_m: FloatArray,
    ) -> np.ndarray:
        """Which candidate fins (k,) are hidden behind a nearer fish's body."""
        T_cam_world = T_world_cam.inverse()
        fin_z = T_cam_world.apply(
            caudal_fin_centre(centre_m[cand], direction[cand], body_length_m[cand])
        )[:, 2]
        # Possible occluders: any fish whose body centre is in front of the camera and nearer
        # than the farthest candidate fin.
        body_c = T_cam_world.apply(centre_m)
        occ = np.flatnonzero((body_c[:, 2] > 0.05) & (body_c[:, 2] < fin_z.max()))
        if len(occ) == 0:
            return np.zeros(len(cand), dtype=bool)
        L = body_length_m[occ]
        corners = _box_corners(
            centre_m[occ], direction[occ], L, BODY_WIDTH_BL * L, BODY_HEIGHT_BL * L
        )
        cc = T_cam_world.apply(corners.reshape(-1, 3)).reshape(-1, 8, 3)
        cc[:, :, 2] = np.maximum(cc[:, :, 2], 0.02)
        uv = project(self.K, cc)
        ob = np.concatenate([uv.min(axis=1), uv.max(axis=1)], axis=1)  # (m, 4)
        fb = fin_boxes[cand]  # (k, 4)
        ix = np.clip(
            np.minimum(fb[:, None, 2], ob[None, :, 2]) - np.maximum(fb[:, None, 0], ob[None, :, 0]),
            0.0,
            None,
        )
        iy = np.clip(
            np.minimum(fb[:, None, 3], ob[None, :, 3]) - np.maximum(fb[:, None, 1], ob[None, :, 1]),
            0.0,
            None,
        )
        area = np.maximum((fb[:, 2] - fb[:, 0]) * (fb[:, 3] - fb[:, 1]), 1e-9)
        cover = ix * iy / area[:, None]
        nearer = body_c[occ, 2][None, :] < fin_z[:, None] - 0.05
        not_self = occ[None, :] != cand[:, None]
        cover = np.where(nearer & not_self, cover, 0.0)
        hidden: np.ndarray = cover.max(axis=1) > self.cfg.occlusion_fraction
        return hidden

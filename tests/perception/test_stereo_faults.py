"""The stereo faults of issue 17, each on the images or boxes that show it.

Low-contrast fins (the refinement's fallback), fins half hidden (the span prior), a crowded
frame (gating before the assignment), fins cut by the image edge, and fins hidden in the
right image (the feature route).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from fishaware.types import Detections
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth
from perception.detector import GroundTruthDetector
from perception.features import FeatureDepth
from perception.stereo import StereoMatchConfig, associate, gated_assignment, touches_border
from sim_tests.render import (
    WaterOptics,
    camera_pose_looking_north,
    random_scene,
    render_stereo,
    to_record,
)

CAL = StereoCalibration.from_rig(StereoRigConfig())
HALF = CAL.scaled(0.5)


def _dets(boxes: np.ndarray, camera: Frame, ids: np.ndarray) -> Detections:
    n = len(boxes)
    return Detections(0.0, camera, boxes, np.ones(n), np.zeros(n, np.int64), ids, None, ids)


def test_a_low_contrast_fin_carries_the_uncertainty_it_has():
    """Fins 4 DN darker than the water under 4 DN of noise: the NCC refinement fails.

    The mask-centroid disparity that used to replace it was off by several sigma of its
    claimed 0.6 px (25 % of the range errors beyond 3 sigma in this scene); the box-centre
    disparity with the box's sigma is what the observation now carries.
    """
    z_m = 2.5
    d_px = float(HALF.disparity_px(z_m))
    H, W = HALF.image_height_px, HALF.image_width_px
    normalised, refined = [], 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        images = []
        for x_px in (480.0, 480.0 - d_px):
            fin = np.zeros((H, W), np.uint8)
            centre = (round(x_px * 16), 300 * 16)
            cv2.ellipse(fin, centre, (5 * 16, 10 * 16), 0, 0, 360, 1, -1, shift=4)
            grey = 110.0 - 4.0 * fin + rng.normal(0.0, 4.0, (H, W))
            images.append(np.dstack([np.clip(grey + 0.5, 0, 255).astype(np.uint8)] * 3))
        lb = np.array([[474.5, 289.5, 485.5, 310.5]]) + rng.normal(0.0, 0.3, 4)
        rb = np.array([[474.5 - d_px, 289.5, 485.5 - d_px, 310.5]]) + rng.normal(0.0, 0.3, 4)
        left = _dets(lb, Frame.CAM_LEFT_OPTICAL, np.array([0]))
        right = _dets(rb, Frame.CAM_RIGHT_OPTICAL, np.array([0]))
        obs, _ = StereoDepth(HALF, DepthConfig()).process(images[0], images[1], left, right)
        assert len(obs) == 1
        sigma_z = float(np.sqrt(obs.cov_m2[0, 2, 2]))
        refined += sigma_z < 0.05  # a refined disparity's sigma (0.2 px) gives ~0.03 m here
        normalised.append((obs.position_m[0, 2] - z_m) / sigma_z)
    e = np.abs(np.array(normalised))
    print(f"|dz| / sigma_z: median {np.median(e):.2f}, max {e.max():.2f}; refined {refined}/40")
    assert refined <= 4  # the scene is one where the refinement fails
    assert np.mean(e <= 3.0) >= 0.95
    assert np.median(e) <= 1.0


def test_a_fin_half_hidden_in_both_views_is_still_matched():
    """A fin 60 % occluded from above (box 0.4 of its height) at 2 m, among textured water.

    Its visible height implies a 0.035 m span, 0.4 of the 0.088 m prior: the old two-sided
    bound refused it. With images the lower side is a cost, not a bound.
    """
    rng = np.random.default_rng(3)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (1200, 1920)).astype(np.float32), (0, 0), 2.0)
    left_img = np.dstack([cv2.normalize(base, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)] * 3)
    z_m = 2.0
    d_px = float(CAL.disparity_px(z_m))
    shift = np.float32([[1, 0, -d_px], [0, 1, 0]])  # a textured plane at 2 m
    right_img = cv2.warpAffine(left_img, shift, (1920, 1200), flags=cv2.INTER_CUBIC)
    full_h = 0.088 * CAL.focal_y_px / z_m  # 58 px
    box = np.array([[900.0, 600.0, 900.0 + 0.5 * full_h, 600.0 + 0.4 * full_h]])
    left = _dets(box, Frame.CAM_LEFT_OPTICAL, np.array([0]))
    right = _dets(box - [d_px, 0, d_px, 0], Frame.CAM_RIGHT_OPTICAL, np.array([0]))
    cfg = StereoMatchConfig()
    m = associate(CAL, left, right, cfg, left_img, right_img)
    print("pairs with images:", len(m), "cost", m.cost)
    assert m.left_index.tolist() == [0] and m.right_index.tolist() == [0]
    # The box's width (x the fin's span / length) already gives it the full span: a fin cut
    # from above passes even the geometry-only bound; one cut in both directions does not.
    assert len(associate(CAL, left, right, cfg)) == 1
    small = np.array([[900.0, 600.0, 900.0 + 0.2 * full_h, 600.0 + 0.4 * full_h]])
    ls = _dets(small, Frame.CAM_LEFT_OPTICAL, np.array([0]))
    rs = _dets(small - [d_px, 0, d_px, 0], Frame.CAM_RIGHT_OPTICAL, np.array([0]))
    assert len(associate(CAL, ls, rs, cfg)) == 0
    assert len(associate(CAL, ls, rs, cfg, left_img, right_img)) == 1


def test_the_gate_acts_before_the_assignment():
    """Issue 17's case: a fin seen only on the left takes another fish's right box.

    Fish B (both views, pair cost 0.0); fin A, left only, overlapping B on the left; fin c,
    right only. A-b (36.8) and B-c (30.4) are above the 30 gate and A-c is infeasible, so an
    assignment that gates afterwards takes A-b and B-c (the only two-pair assignment), then
    drops both: B is lost. Gating first keeps B-b.
    """
    left = _dets(
        np.array([[880.6, 561.2, 919.4, 638.8], [835.6, 506.7, 959.5, 656.6]]),
        Frame.CAM_LEFT_OPTICAL,
        np.array([1, 0]),
    )
    right = _dets(
        np.array([[843.6, 561.2, 882.4, 638.8], [808.2, 521.9, 928.9, 671.4]]),
        Frame.CAM_RIGHT_OPTICAL,
        np.array([1, 2]),
    )
    m = associate(CAL, left, right, StereoMatchConfig())
    print("pairs", list(zip(m.left_index, m.right_index, np.round(m.cost, 2), strict=True)))
    assert m.left_index.tolist() == [0] and m.right_index.tolist() == [0]
    assert m.cost[0] < 1.0
    # The same on the costs the issue reports: 113.8 for the intruder, 0.5 for B's own pair.
    rows, cols = gated_assignment(np.array([[0.5, 60.0], [113.8, 1e9]]), 30.0)
    assert rows.tolist() == [0] and cols.tolist() == [0]
    # A pair is kept while it is cheaper than leaving both its boxes unmatched.
    rows, cols = gated_assignment(np.array([[29.0, 1e9], [1e9, 31.0]]), 30.0)
    assert rows.tolist() == [0] and cols.tolist() == [0]


@pytest.fixture(scope="module")
def edge_frames():
    """Half-resolution frames with fins straddling the image border, clear water."""
    T = camera_pose_looking_north()
    out = []
    for seed in range(500, 506):
        rng = np.random.default_rng(seed)
        scene = random_scene(HALF, T, rng, 30, margin_frac=-0.04)
        r = render_stereo(HALF, T, *scene, WaterOptics.clear(), rng)
        det = GroundTruthDetector([to_record(r, 8, 0.3)], 0.03, seed)
        left = det.detect(r.frame.left, 0.0, Frame.CAM_LEFT_OPTICAL)
        right = det.detect(r.frame.right, 0.0, Frame.CAM_RIGHT_OPTICAL)
        out.append((r, left, right))
    return out


def _cut_truth(r) -> np.ndarray:
    W, H = HALF.image_width_px, HALF.image_height_px
    cut = np.zeros(len(r.fish_id), dtype=bool)
    for view in (r.left, r.right):
        b = view.xyxy_px
        with np.errstate(invalid="ignore"):
            cut |= (b[:, 0] <= 0) | (b[:, 1] <= 0) | (b[:, 2] >= W - 1) | (b[:, 3] >= H - 1)
    return cut


@pytest.mark.parametrize("pipeline", ["segment_depth", "bbox_depth", "feature"])
def test_fins_cut_by_the_image_edge_are_refused_and_counted(edge_frames, pipeline):
    route = (
        FeatureDepth(HALF) if pipeline == "feature" else StereoDepth(HALF, DepthConfig(pipeline))
    )
    cut_seen = refused = observed_cut = observed = 0
    for r, left, right in edge_frames:
        cut = _cut_truth(r)
        cut_ids = r.fish_id[cut & r.visible_in_both(8, 0.3)]
        obs, m = route.process(r.frame.left, r.frame.right, left, right)
        cut_seen += len(cut_ids)
        refused += m.border_refused
        observed_cut += int(np.isin(obs.gt_fish_id, cut_ids).sum())
        observed += len(obs)
        boxes = left.xyxy_px[np.isin(left.gt_fish_id, obs.gt_fish_id)]
        assert not touches_border(HALF, boxes, 0.05).any()
    print(
        f"{pipeline}: {cut_seen} fins cut by the edge and visible in both, {refused} refused, "
        f"{observed_cut} observed; {observed} observations in all"
    )
    assert cut_seen >= 10  # the scenes do cut fins
    assert observed_cut == 0
    assert refused >= 0.8 * cut_seen
    assert observed >= 100


def test_the_feature_route_needs_the_fin_in_the_right_image():
    """Fins hidden on the right (occluded there) used to take their occluder's disparity.

    On these four frames (40 fish, half resolution) the old route observed four such fins at
    -38 to -81 % of their range; now none, with or without right detections.
    """
    T = camera_pose_looking_north()
    route = FeatureDepth(HALF)
    hidden_total = unsupported = 0
    for seed in (0, 3, 5, 7):
        rng = np.random.default_rng(seed)
        r = render_stereo(HALF, T, *random_scene(HALF, T, rng, 40), WaterOptics.clear(), rng)
        det = GroundTruthDetector([to_record(r, 8, 0.3)], 0.03, seed=seed)
        left = det.detect(r.frame.left, 0.0, Frame.CAM_LEFT_OPTICAL)
        right = det.detect(r.frame.right, 0.0, Frame.CAM_RIGHT_OPTICAL)
        hidden = np.setdiff1d(left.gt_fish_id, right.gt_fish_id)
        hidden_total += len(hidden)
        for dets in (right, None):
            obs, stats = route.process(r.frame.left, r.frame.right, left, dets)
            assert not np.isin(obs.gt_fish_id, hidden).any()
            assert len(obs) >= 18
            unsupported += stats.unsupported
    print(f"{hidden_total} fins seen on the left only; {unsupported} refused as unsupported")
    assert hidden_total >= 4 and unsupported >= 4

import cv2
import numpy as np
import pytest

from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from fishaware.types import Detections
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth, observations_from_detections
from perception.segment import mask_centroids, segment_in_box
from perception.stereo import StereoMatchConfig, associate, refine_disparity, search_along_rows

CAL = StereoCalibration.from_rig(StereoRigConfig())


def _boxes_for(points: np.ndarray, size_m: float, camera: Frame) -> np.ndarray:
    c = CAL.project(points, camera)
    half = 0.5 * size_m * CAL.focal_px / points[:, 2]
    return np.column_stack([c - half[:, None], c + half[:, None]])


def _dets(boxes: np.ndarray, camera: Frame, ids: np.ndarray) -> Detections:
    n = len(boxes)
    return Detections(0.0, camera, boxes, np.ones(n), np.zeros(n, np.int64), ids, None, ids)


def test_geometry_only_association_and_triangulation_recover_fins():
    rng = np.random.default_rng(4)
    n = 25
    z = rng.uniform(0.5, 4.0, n)
    p = np.column_stack([rng.uniform(-0.5, 0.5, n) * z, rng.uniform(-0.3, 0.3, n) * z, z])
    ids = np.arange(n)
    left = _dets(_boxes_for(p, 0.09, Frame.CAM_LEFT_OPTICAL), Frame.CAM_LEFT_OPTICAL, ids)
    perm = rng.permutation(n)[: n - 3]  # three fins unseen on the right
    right = _dets(
        _boxes_for(p[perm], 0.09, Frame.CAM_RIGHT_OPTICAL), Frame.CAM_RIGHT_OPTICAL, ids[perm]
    )
    obs = observations_from_detections(CAL, left, right, DepthConfig())
    print(
        "matched",
        len(obs),
        "of",
        n - 3,
        "max position error",
        np.abs(obs.position_m - p[obs.gt_fish_id]).max(),
    )
    assert len(obs) == n - 3
    np.testing.assert_array_equal(obs.track_id, obs.gt_fish_id)
    np.testing.assert_allclose(obs.position_m, p[obs.gt_fish_id], atol=1e-9)
    # Body length from the 0.09 m fin box and fin_height_bl = 0.2: 0.45 m.
    np.testing.assert_allclose(obs.body_length_m, 0.45, rtol=1e-6)
    sz = np.sqrt(obs.cov_m2[:, 2, 2])
    zz = obs.position_m[:, 2]
    assert np.all(np.diff(sz[np.argsort(zz)]) >= 0)  # depth noise grows with range


def test_association_rejects_pairs_outside_the_disparity_window_and_rows():
    p = np.array([[0.0, 0.0, 0.8]])
    left = _dets(_boxes_for(p, 0.09, Frame.CAM_LEFT_OPTICAL), Frame.CAM_LEFT_OPTICAL, np.array([0]))
    rb = _boxes_for(p, 0.09, Frame.CAM_RIGHT_OPTICAL)
    cfg = StereoMatchConfig(range_min_m=1.5, range_max_m=4.0)  # fin at 0.8 m is too near
    assert len(associate(CAL, left, _dets(rb, Frame.CAM_RIGHT_OPTICAL, np.array([0])), cfg)) == 0
    shifted = rb + np.array([0, 60, 0, 60])  # 60 px off the row
    cfg = StereoMatchConfig()
    assert (
        len(associate(CAL, left, _dets(shifted, Frame.CAM_RIGHT_OPTICAL, np.array([0])), cfg)) == 0
    )
    assert len(associate(CAL, left, _dets(rb, Frame.CAM_RIGHT_OPTICAL, np.array([0])), cfg)) == 1
    with pytest.raises(ValueError, match="expected left then right"):
        associate(CAL, left, left, cfg)


def _textured(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


@pytest.mark.parametrize("true_d", [20.0, 37.3, 80.75])
def test_refine_disparity_recovers_sub_pixel_shift(true_d: float):
    base = _textured(200, 400, 5)
    # Right image = left shifted left by true_d (sub-pixel via warpAffine).
    M = np.float32([[1, 0, -true_d], [0, 1, 0]])
    right = cv2.warpAffine(base, M, (400, 200), flags=cv2.INTER_CUBIC)
    box = np.array([200.0, 70.0, 260.0, 130.0])
    d, score = refine_disparity(CAL, base, right, box, round(true_d) + 1.0, 3.0)
    print(f"true {true_d} px refined {d:.3f} px NCC {score:.3f}")
    assert abs(d - true_d) < 0.12
    assert score > 0.9


def test_row_search_finds_the_right_box_without_a_right_detector():
    base = _textured(300, 600, 6)
    true_d = 55.0
    M = np.float32([[1, 0, -true_d], [0, 1, 0]])
    right = cv2.warpAffine(base, M, (600, 300))
    left = _dets(np.array([[300.0, 100.0, 360.0, 150.0]]), Frame.CAM_LEFT_OPTICAL, np.array([7]))
    small = StereoCalibration.from_rig(StereoRigConfig(image_width_px=600, image_height_px=300))
    m = search_along_rows(small, left, base, right, StereoMatchConfig())
    assert len(m) == 1
    np.testing.assert_allclose(m.right_box_rect_px[0], [245.0, 100.0, 305.0, 150.0], atol=1.0)


def test_in_box_segmentation_finds_a_dark_blob_and_its_centroid():
    rng = np.random.default_rng(7)
    img = np.clip(rng.normal(120, 4, (120, 160, 3)), 0, 255).astype(np.uint8)
    cv2.ellipse(img, (83, 61), (14, 9), 20, 0, 360, (50, 60, 55), -1)
    dets = _dets(np.array([[60.5, 45.5, 106.5, 77.5]]), Frame.CAM_LEFT_OPTICAL, np.array([0]))
    mask = segment_in_box(img, dets.box_int_px[0])
    truth = np.zeros(img.shape[:2], np.uint8)
    cv2.ellipse(truth, (83, 61), (14, 9), 20, 0, 360, 1, -1)
    x1, y1, x2, y2 = dets.box_int_px[0]
    crop = truth[y1:y2, x1:x2].astype(bool)
    iou = (mask & crop).sum() / (mask | crop).sum()
    c = mask_centroids(dets, (mask,))[0]
    print("IoU", iou, "centroid", c)
    assert iou > 0.9
    np.testing.assert_allclose(c, [83, 61], atol=0.3)


def test_stereo_depth_bbox_and_segment_agree_on_a_synthetic_pair():
    img = np.full((1200, 1920, 3), 110, np.uint8)
    right = img.copy()
    z = 1.5
    d = CAL.focal_px * CAL.baseline_m / z
    tex = _textured(60, 40, 8)
    for im, x in ((img, 900), (right, 900 - round(d))):
        im[500:560, x : x + 40] = np.stack([tex // 2] * 3, axis=-1)
    lb = np.array([[899.5, 499.5, 939.5, 559.5]])
    rb = lb - np.array([round(d), 0, round(d), 0])
    left = _dets(lb, Frame.CAM_LEFT_OPTICAL, np.array([0]))
    rdet = _dets(rb, Frame.CAM_RIGHT_OPTICAL, np.array([0]))
    for pipe in ("segment_depth", "bbox_depth"):
        obs, _ = StereoDepth(CAL, DepthConfig(pipeline=pipe)).process(img, right, left, rdet)
        print(pipe, obs.position_m)
        assert len(obs) == 1
        assert abs(obs.position_m[0, 2] - CAL.focal_px * CAL.baseline_m / round(d)) < 0.01


def test_segment_depth_uses_masks_from_a_segmentation_head_when_given():
    img = np.full((1200, 1920, 3), 110, np.uint8)
    right = img.copy()
    d = 37
    tex = _textured(60, 40, 9)
    for im, x in ((img, 900), (right, 900 - d)):
        im[500:560, x : x + 40] = np.stack([tex // 2] * 3, axis=-1)
    lb = np.array([[899.5, 499.5, 939.5, 559.5]])
    half = np.zeros((60, 41), bool)  # box_int_px covers x 899..940, y 499..560
    half[:, :21] = True  # the head says: only the left half is fin
    left = Detections(0.0, Frame.CAM_LEFT_OPTICAL, lb, np.ones(1), np.zeros(1, np.int64),
                      np.array([3]), (np.pad(half, ((0, 1), (0, 0))),), np.array([0]))  # fmt: skip
    rdet = _dets(lb - [d, 0, d, 0], Frame.CAM_RIGHT_OPTICAL, np.array([0]))
    obs, _ = StereoDepth(CAL, DepthConfig()).process(img, right, left, rdet)
    u = CAL.focal_px * obs.position_m[0, 0] / obs.position_m[0, 2] + CAL.cx1_px
    print("fin point u from the given mask", u, "box centre", lb[0, [0, 2]].mean())
    assert abs(u - (899 + 10)) < 0.5  # centroid of columns 899..919
    assert obs.track_id.tolist() == [3]
    assert abs(obs.position_m[0, 2] - CAL.focal_px * CAL.baseline_m / d) < 0.005

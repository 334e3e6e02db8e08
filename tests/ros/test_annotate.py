"""The annotated-image node's drawing (the paper's DepthPlotter): ring, id and 3D position."""

import numpy as np
import pytest

from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from fishaware.types import FishObservations

pytestmark = pytest.mark.ros


def _obs(positions, ids):
    n = len(positions)
    return FishObservations(
        1.0, Frame.CAM_LEFT_OPTICAL, np.asarray(positions, float),
        np.tile(np.eye(3) * 1e-4, (n, 1, 1)), np.asarray(ids), np.full(n, 0.3), np.full(n, 0.02),
    )  # fmt: skip


def drawn(img, before):
    """Boolean mask of the pixels the annotation changed (text is anti-aliased in OpenCV 5)."""
    return np.any(img != before, axis=2)


def ring_pixels(mask, u, v, r_in, r_out):
    h, w = mask.shape
    yy, xx = np.mgrid[0:h, 0:w]
    d = np.hypot(xx - u, yy - v)
    return int(mask[(d >= r_in) & (d <= r_out)].sum())


def test_annotate_draws_a_ring_and_a_label_at_each_projected_fin():
    from bridge.ros.nodes import ANNOTATION_BGR, annotate
    from perception.calibration import StereoCalibration

    rig = StereoRigConfig(image_width_px=640, image_height_px=400)
    K = StereoCalibration.from_rig(rig).P1[:, :3]
    # Two fins in view (one to the left and up, one to the right and down), one behind.
    fins = [[-0.3, -0.2, 1.5], [0.25, 0.15, 2.0], [0.0, 0.0, -1.0]]
    before = np.full((400, 640, 3), 40, np.uint8)
    img = annotate(before.copy(), _obs(fins, [3, 45, 7]), K)
    mask = drawn(img, before)
    # The ring is in the annotation colour exactly; the text's pixels tend to it.
    assert np.all(img[mask][:, 0] <= 40) and np.all(img[mask][:, 1] == img[mask][:, 2])
    uv = [(K @ p)[:2] / (K @ p)[2] for p in np.asarray(fins[:2])]
    for (u, v), fin in zip(uv, fins, strict=False):
        exact = drawn(img, np.broadcast_to(np.uint8(ANNOTATION_BGR), img.shape)) == 0
        ring = ring_pixels(exact, u, v, 4.5, 7.5)  # the ring: radius 6, 2 px wide, exact colour
        centre = ring_pixels(mask, u, v, 0.0, 3.0)  # the fin itself stays visible
        label = int(mask[round(v) - 8 : round(v) + 8, round(u) + 10 : round(u) + 200].sum())
        print(f"fin {fin} -> ({u:.1f}, {v:.1f}) px: ring {ring} px, centre {centre}, label {label}")
        assert ring > 25 and centre == 0 and label > 80
    # Nothing else: every drawn pixel is near a fin's ring or in its label box.
    near = np.zeros_like(mask)
    for u, v in uv:
        near[max(0, round(v) - 12) : round(v) + 12, max(0, round(u) - 10) : round(u) + 260] = True
    print(f"drawn pixels {mask.sum()}, outside the fins' boxes {int((mask & ~near).sum())}")
    assert not (mask & ~near).any()


def test_the_label_carries_the_id_and_the_position():
    from bridge.ros.nodes import annotate

    K = np.array([[400.0, 0, 320], [0, 400.0, 200], [0, 0, 1]])

    def label(pos, tid):
        img = np.zeros((400, 640, 3), np.uint8)
        annotate(img, _obs([pos], [tid]), K)
        return drawn(img, np.zeros_like(img))[190:210, 330:640]

    base = label([0.0, 0.0, 1.5], 3)
    other_id = label([0.0, 0.0, 1.5], 8)
    other_z = label([0.0, 0.0, 1.9], 3)  # same projection, other range
    d_id, d_z = int((base ^ other_id).sum()), int((base ^ other_z).sum())
    print(f"label pixels differing: other id {d_id}, other z {d_z}")
    assert d_id > 10 and d_z > 10

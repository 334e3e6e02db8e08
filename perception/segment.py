"""Weight-free segmentation of a fin inside its detection box, and mask centroids.

The paper prompted SAM ViT-B with each box (section 2.3.4); at ~0.1-0.9 s per frame that is the
slow part of their SegmentDepth. Inside a tight fin box the problem is simpler: the fin is the
region that differs from the water around it. The water colour is estimated from a ring just
outside the box (the median, robust to neighbouring fish), each pixel's colour distance from
it (mean absolute difference over the channels) is thresholded with Otsu's method, and the
connected component that is large and near the box centre is kept.
That costs tens of microseconds per fin (``benchmarks/bench_perception.py``).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from fishaware.frames import FloatArray
from fishaware.types import Detections


def segment_in_box(
    image: NDArray[np.uint8],
    box_int_px: NDArray[np.int64],
    ring_px: int = 4,
    max_side_px: int = 64,
) -> NDArray[np.bool_]:
    """Boolean mask (h, w) of the object inside one integer box ``x1, y1, x2, y2`` (raw px).

    Args:
        image: (H, W, 3) or (H, W) uint8 image.
        box_int_px: (4,) integer box; the mask covers ``[y1:y2, x1:x2]`` clipped to the image.
        ring_px: width of the ring outside the box that samples the background, px.
        max_side_px: boxes larger than this are segmented at reduced resolution (area
            averaging, which also suppresses noise) and the mask is scaled back up; near fins
            cover thousands of pixels and their centroid does not need all of them.
    """
    H, W = image.shape[:2]
    x1, y1, x2, y2 = (int(v) for v in box_int_px)
    h, w = max(y2 - y1, 0), max(x2 - x1, 0)
    mask = np.zeros((h, w), dtype=bool)
    cx1, cy1, cx2, cy2 = max(x1, 0), max(y1, 0), min(x2, W), min(y2, H)
    if cx2 - cx1 < 2 or cy2 - cy1 < 2:
        return mask
    ox1, oy1 = max(x1 - ring_px, 0), max(y1 - ring_px, 0)
    ox2, oy2 = min(x2 + ring_px, W), min(y2 + ring_px, H)
    outer = image[oy1:oy2, ox1:ox2]
    ch = 1 if outer.ndim == 2 else outer.shape[2]
    # Background: median of the ring around the box (top, bottom, left, right strips).
    iy0, iy1, ix0, ix1 = cy1 - oy1, cy2 - oy1, cx1 - ox1, cx2 - ox1
    strips = [outer[:iy0], outer[iy1:], outer[iy0:iy1, :ix0], outer[iy0:iy1, ix1:]]
    ring = np.concatenate([s.reshape(-1, ch) for s in strips])
    if len(ring) == 0:  # box fills the whole image: fall back to its border
        ring = np.concatenate([outer[0].reshape(-1, ch), outer[-1].reshape(-1, ch)])
    step = max(1, len(ring) // 128)
    inner = np.ascontiguousarray(outer[iy0:iy1, ix0:ix1])
    full_hw = inner.shape[:2]
    f = max_side_px / max(full_hw)
    if f < 1.0:
        small = (max(2, round(full_hw[1] * f)), max(2, round(full_hw[0] * f)))
        inner = np.asarray(cv2.resize(inner, small, interpolation=cv2.INTER_AREA), np.uint8)
    sample = ring[::step]
    bgc = np.partition(sample, len(sample) // 2, axis=0)[len(sample) // 2]  # median
    scalar = (*(float(v) for v in np.round(np.atleast_1d(bgc))), 0.0, 0.0, 0.0)[:4]
    diff = cv2.absdiff(inner, scalar)  # type: ignore[call-overload]  # a cv2 Scalar
    dist = diff if ch == 1 else cv2.transform(diff, np.full((1, ch), 1.0 / ch))
    if int(dist.max()) <= 0:
        return mask
    d8 = cv2.normalize(dist, None, 0, 255, cv2.NORM_MINMAX)
    _, fg = cv2.threshold(d8, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 1:
        return mask
    # Keep the largest component, preferring those near the box centre (the detected object).
    centre = np.array([inner.shape[1] / 2.0, inner.shape[0] / 2.0])
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    off = np.linalg.norm((cents[1:] - centre) / np.maximum(centre, 1.0), axis=1)
    best = 1 + int(np.argmax(area / (1.0 + off**2)))
    sel = (labels == best).astype(np.uint8)
    if sel.shape != full_hw:
        sel = cv2.resize(sel, (full_hw[1], full_hw[0]), interpolation=cv2.INTER_NEAREST)
    mask[cy1 - y1 : cy2 - y1, cx1 - x1 : cx2 - x1] = sel.astype(bool)
    return mask


def segment_detections(image: NDArray[np.uint8], dets: Detections) -> tuple[NDArray[np.bool_], ...]:
    """In-box masks for every detection, each covering that row's ``box_int_px``."""
    return tuple(segment_in_box(image, b) for b in dets.box_int_px)


def mask_centroids(dets: Detections, masks: tuple[NDArray[np.bool_], ...]) -> FloatArray:
    """(n, 2) raw-pixel centroids of the masks; the box centre where a mask is empty.

    Pixel ``(i, j)`` of a crop covers ``[x1 + j, x1 + j + 1)``: its centre is ``x1 + j + 0.5``
    in continuous coordinates, which is ``x1 + j`` in OpenCV's pixel-centre convention.
    """
    out = dets.centre_px.copy()
    boxes = dets.box_int_px
    for i, m in enumerate(masks):
        if m.size == 0:
            continue
        mo = cv2.moments(m.view(np.uint8), binaryImage=True)
        if mo["m00"] <= 0:
            continue
        out[i, 0] = boxes[i, 0] + mo["m10"] / mo["m00"]
        out[i, 1] = boxes[i, 1] + mo["m01"] / mo["m00"]
    return out

"""Weight-free segmentation of a fin inside its detection box, and mask centroids.

The paper prompted SAM ViT-B with each box (section 2.3.4); at ~0.1-0.9 s per frame that is the
slow part of their SegmentDepth. Inside a tight fin box the problem is simpler: the fin is the
region that differs from the water around it. The water colour is estimated from a ring just
outside the box (the median, robust to neighbouring fish), each pixel's colour distance from it
is thresholded with Otsu's method, and the connected component nearest the box centre is kept.
That costs tens of microseconds per fin (``benchmarks/bench_perception.py``).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from fishaware.frames import FloatArray
from fishaware.types import Detections


def _to_grey_float(image: np.ndarray) -> NDArray[np.float32]:
    return np.asarray(image, dtype=np.float32)


def segment_in_box(
    image: NDArray[np.uint8], box_int_px: NDArray[np.int64], ring_px: int = 4
) -> NDArray[np.bool_]:
    """Boolean mask (h, w) of the object inside one integer box ``x1, y1, x2, y2`` (raw px).

    Args:
        image: (H, W, 3) or (H, W) uint8 image.
        box_int_px: (4,) integer box; the mask covers ``[y1:y2, x1:x2]`` clipped to the image.
        ring_px: width of the ring outside the box that samples the background, px.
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
    outer = _to_grey_float(image[oy1:oy2, ox1:ox2])
    inner_sel = np.zeros(outer.shape[:2], dtype=bool)
    inner_sel[cy1 - oy1 : cy2 - oy1, cx1 - ox1 : cx2 - ox1] = True
    ring = outer[~inner_sel]
    if ring.size == 0:  # box fills the whole image: fall back to the box border
        border = np.ones(outer.shape[:2], dtype=bool)
        border[1:-1, 1:-1] = False
        ring = outer[border]
    bg = np.median(ring.reshape(len(ring), -1), axis=0)
    inner = outer[cy1 - oy1 : cy2 - oy1, cx1 - ox1 : cx2 - ox1]
    diff = inner - bg if inner.ndim == 2 else inner - bg[None, None, :]
    dist = np.abs(diff) if inner.ndim == 2 else np.sqrt(np.sum(diff * diff, axis=2))
    top = float(dist.max())
    if top <= 1e-3:
        return mask
    d8 = np.clip(dist * (255.0 / top), 0, 255).astype(np.uint8)
    _, fg = cv2.threshold(d8, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 1:
        return mask
    # Keep the largest component, preferring those near the box centre (the detected object).
    centre = np.array([(cx2 - cx1) / 2.0, (cy2 - cy1) / 2.0])
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    off = np.linalg.norm((cents[1:] - centre) / np.maximum(centre, 1.0), axis=1)
    best = 1 + int(np.argmax(area / (1.0 + off**2)))
    mask[cy1 - y1 : cy2 - y1, cx1 - x1 : cx2 - x1] = labels == best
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
        if m.size == 0 or not m.any():
            continue
        ys, xs = np.nonzero(m)
        out[i, 0] = boxes[i, 0] + xs.mean()
        out[i, 1] = boxes[i, 1] + ys.mean()
    return out

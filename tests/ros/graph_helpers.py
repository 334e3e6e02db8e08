"""Test doubles for the ROS graph tests: synthetic stereo images and a detector for them.

The images carry bright rectangles ("fins") on a dark background with a known disparity, so the
range the graph reports can be checked against ``f b / d``. ``BlobDetector`` finds them by
thresholding (it stands in for the user's fin model in a test; it is not a fish detector).
"""

import cv2
import numpy as np

from fishaware.types import Detections

WIDTH_PX, HEIGHT_PX = 640, 400


class BlobDetector:
    name = "blob"

    def detect(self, image, stamp_s, camera):
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        _n, _, stats, _ = cv2.connectedComponentsWithStats((grey > 128).astype(np.uint8))
        boxes = [[x, y, x + w, y + h] for x, y, w, h, area in stats[1:] if area >= 20]
        if not boxes:
            return Detections.empty(stamp_s, camera)
        k = len(boxes)
        return Detections(
            stamp_s, camera, np.asarray(boxes, float), np.full(k, 0.9),
            np.zeros(k, np.int64), np.zeros(k, np.int64) - 1,
        )  # fmt: skip


def stereo_pair(disparity_px: float, u_px: float = 320.0, v_px: float = 200.0, size_px: int = 30):
    """Left and right images of one textured rectangle at ``disparity_px``."""
    rng = np.random.default_rng(int(disparity_px * 100))
    texture = rng.integers(150, 255, (size_px, size_px, 3), dtype=np.uint8)
    imgs = []
    for shift in (0.0, disparity_px):
        img = np.full((HEIGHT_PX, WIDTH_PX, 3), 20, np.uint8)
        x0, y0 = round(u_px - shift - size_px / 2), round(v_px - size_px / 2)
        img[y0 : y0 + size_px, x0 : x0 + size_px] = texture
        imgs.append(img)
    return imgs[0], imgs[1]

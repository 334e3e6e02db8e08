"""Rendered scenes whose fin depth is a known function of the image row.

A monocular test model that returns ``y_n = (y + 0.5) / h`` at every pixel is then an exact
relative inverse-depth map of the scene (``1/Z = a - b y_n``, scale and shift unknown to the
route), so the monocular route, its scale fit and the stereo routes can be compared on the
same rendered frames.
"""

from __future__ import annotations

import numpy as np

from fishaware.pose import Pose
from perception.calibration import StereoCalibration

INV_DEPTH_A = 1.6  # 1/Z at the top row, 1/m (Z = 0.63 m)
INV_DEPTH_B = 1.3  # decrease of 1/Z to the bottom row, 1/m (Z = 3.3 m there)


def row_depth_scene(
    calib: StereoCalibration, rng: np.random.Generator, n: int
) -> tuple[Pose, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Camera pose and fish (centres, directions, lengths, ids) with ``1/Z = a - b y_n``."""
    from sim_tests.fish_geometry import FIN_OFFSET_BL
    from sim_tests.render import camera_pose_looking_north

    T = camera_pose_looking_north()
    W, H = calib.image_width_px, calib.image_height_px
    u = rng.uniform(0.06 * W, 0.94 * W, n)
    v = rng.uniform(0.08 * H, 0.92 * H, n)
    z = 1.0 / (INV_DEPTH_A - INV_DEPTH_B * (v + 0.5) / H)
    K = calib.K1
    fin_cam = np.column_stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z])
    heading = rng.uniform(-np.pi, np.pi, n)
    d = np.column_stack([np.cos(heading), np.sin(heading), np.zeros(n)])
    bl = rng.normal(0.44, 0.04, n)
    centre = T.apply(fin_cam) + FIN_OFFSET_BL * bl[:, None] * d
    return T, centre, d, bl, np.arange(n, dtype=np.int64)

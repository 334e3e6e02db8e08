"""The vehicle's physical description shared by the simulator, perception and planner.

The stereo rig defaults to the paper's (Føre et al. 2025, section 2.1): two 1920x1200 cameras,
42 mm baseline, 25 fps. The focal length follows from a field of view; 72 deg horizontal gives
f ~ 1320 px, so a fin at 0.7 m shifts ~80 px between the views. ``T_body_cam`` places the left
camera on the vehicle: ``rpy_deg = (0, 0, 0)`` looks straight ahead along body +x.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from fishaware.config import spec
from fishaware.frames import R_FRD_OPTICAL, FloatArray, Frame
from fishaware.pose import Pose, rpy_to_matrix


@dataclass(frozen=True, slots=True)
class StereoRigConfig:
    """Ideal (pinhole, rectified) description of the stereo camera and its mount."""

    image_width_px: int = spec(1920, 16, 8192, "image width of one camera, px")
    image_height_px: int = spec(1200, 16, 8192, "image height of one camera, px")
    hfov_deg: float = spec(72.0, 5.0, 170.0, "horizontal field of view in water, deg")
    baseline_m: float = spec(0.042, 0.005, 2.0, "distance between the optical centres, m")
    fps: float = spec(25.0, 0.1, 240.0, "frame rate, Hz")
    mount_position_m: tuple[float, float, float] = spec(
        (0.22, 0.0, -0.05), doc="left camera centre in body FRD, m"
    )
    mount_rpy_deg: tuple[float, float, float] = spec(
        (0.0, 0.0, 0.0), doc="camera roll, pitch (positive up), yaw relative to looking ahead, deg"
    )

    @property
    def focal_px(self) -> float:
        """Focal length in pixels from the horizontal field of view."""
        return 0.5 * self.image_width_px / float(np.tan(np.deg2rad(self.hfov_deg) / 2.0))

    @property
    def K(self) -> FloatArray:
        """(3, 3) camera matrix shared by both (ideal, rectified) cameras."""
        f = self.focal_px
        return np.array(
            [
                [f, 0.0, (self.image_width_px - 1) / 2.0],
                [0.0, f, (self.image_height_px - 1) / 2.0],
                [0.0, 0.0, 1.0],
            ]
        )

    def T_body_cam(self) -> Pose:
        """T_body_frd_cam_left_optical: maps left-camera optical points into the body frame."""
        r, p, y = np.deg2rad(self.mount_rpy_deg)
        R = rpy_to_matrix(r, p, y) @ R_FRD_OPTICAL
        return Pose(R, np.asarray(self.mount_position_m), Frame.BODY_FRD, Frame.CAM_LEFT_OPTICAL)

    def T_left_right(self) -> Pose:
        """T_cam_left_cam_right: the right camera sits ``baseline_m`` along left +x."""
        return Pose(
            np.eye(3),
            np.array([self.baseline_m, 0.0, 0.0]),
            Frame.CAM_LEFT_OPTICAL,
            Frame.CAM_RIGHT_OPTICAL,
        )


@dataclass(frozen=True, slots=True)
class VehicleBodyConfig:
    """Size and look of the vehicle (BlueROV2 heavy: 457 x 575 x 254 mm)."""

    length_m: float = spec(0.457, 0.05, 10.0, "hull length, m")
    width_m: float = spec(0.575, 0.05, 10.0, "hull width including thrusters, m")
    height_m: float = spec(0.254, 0.05, 10.0, "hull height, m")
    hull_radius_m: float = spec(
        0.37, 0.01, 10.0, "radius of the horizontal circle that bounds the hull, m"
    )
    colour: Literal["yellow", "white", "black", "grey"] = spec(
        "black", doc="hull colour (salmon keep farther from yellow than from white objects)"
    )

"""Stereo calibration: two pinhole cameras with distortion, their relative pose, rectification.

The convention is OpenCV's (``stereoCalibrate``/``stereoRectify``): a point ``p_l`` in the
left optical frame is ``p_r = R @ p_l + T`` in the right one, and ``T`` is in metres here
(loaders convert from the unit a file declares). Rectification (``R1, R2, P1, P2, Q``) is taken
from the file when it has it and computed with ``cv2.stereoRectify`` otherwise.

Only points and small regions are rectified, never whole frames: ``rectify_points`` maps raw
pixels into the rectified views, where a fin's left and right images share a row and depth is
``Z = f b / d``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np

from fishaware.frames import FloatArray, Frame
from fishaware.rig import StereoRigConfig

TranslationUnit = Literal["m", "mm"]
UNIT_SCALE_M: dict[str, float] = {"m": 1.0, "mm": 1e-3}
BASELINE_RANGE_M = (0.005, 2.0)


class CalibrationError(ValueError):
    """A calibration a user must fix: the file, the field, what was expected and what was found."""

    def __init__(self, source: str, field_name: str, expected: str, found: object) -> None:
        self.source = source
        self.field_name = field_name
        self.expected = expected
        self.found = found
        super().__init__(f"{source}: {field_name}: expected {expected}, found {found}")


def _matrix(source: str, name: str, value: Any, shape: tuple[int, ...]) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(source, name, f"a numeric array of shape {shape}", value) from None
    if arr.shape != shape:
        raise CalibrationError(source, name, f"shape {shape}", f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(source, name, "finite values", "NaN or inf")
    return arr


def _camera_matrix(source: str, name: str, value: Any) -> FloatArray:
    K = _matrix(source, name, value, (3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CalibrationError(
            source, name, "positive focal lengths fx, fy", f"fx={K[0, 0]:g}, fy={K[1, 1]:g}"
        )
    if abs(K[2, 2] - 1.0) > 1e-9 or np.any(K[2, :2] != 0) or K[1, 0] != 0:
        raise CalibrationError(source, name, "an upper-triangular K with K[2,2] = 1", K.tolist())
    return K


def _distortion(source: str, name: str, value: Any) -> FloatArray:
    D = np.asarray(value if value is not None else [], dtype=np.float64).reshape(-1)
    if D.size not in (0, 4, 5, 8, 12, 14):
        raise CalibrationError(source, name, "0, 4, 5, 8, 12 or 14 coefficients", D.size)
    if not np.all(np.isfinite(D)):
        raise CalibrationError(source, name, "finite values", "NaN or inf")
    return np.zeros(5) if D.size == 0 else D


def _rotation(source: str, name: str, value: Any) -> FloatArray:
    R = _matrix(source, name, value, (3, 3))
    err = float(np.max(np.abs(R @ R.T - np.eye(3))))
    if err > 1e-4 or np.linalg.det(R) < 0:
        raise CalibrationError(
            source,
            name,
            "an orthonormal rotation (|R R^T - I| <= 1e-4, det +1)",
            f"|R R^T - I| = {err:.2e}, det = {np.linalg.det(R):.4f}",
        )
    return R


def _slice_patch(image: np.ndarray, x0: int, y0: int, w: int, h: int) -> np.ndarray:
    """``image[y0:y0+h, x0:x0+w]`` with zeros where the region leaves the image."""
    H, W = image.shape[:2]
    if x0 >= 0 and y0 >= 0 and x0 + w <= W and y0 + h <= H:
        return image[y0 : y0 + h, x0 : x0 + w]
    out = np.zeros((h, w, *image.shape[2:]), dtype=image.dtype)
    sx0, sy0 = max(x0, 0), max(y0, 0)
    sx1, sy1 = min(x0 + w, W), min(y0 + h, H)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = image[sy0:sy1, sx0:sx1]
    return out


def _interp_matrix(x: FloatArray, nodes: FloatArray) -> FloatArray:
    """(len(x), len(nodes)) linear-interpolation weights of ``x`` between sorted ``nodes``."""
    i = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, len(nodes) - 2)
    t = (x - nodes[i]) / (nodes[i + 1] - nodes[i])
    A = np.zeros((len(x), len(nodes)))
    A[np.arange(len(x)), i] = 1.0 - t
    A[np.arange(len(x)), i + 1] = t
    return A


@dataclass(frozen=True, slots=True)
class StereoCalibration:
    """A calibrated stereo pair with its rectification.

    Attributes:
        image_width_px, image_height_px: size of one camera's image, px.
        K1, K2: (3, 3) camera matrices of the left and right cameras, px.
        D1, D2: OpenCV distortion coefficients (5 or more).
        R: (3, 3) rotation, right <- left (``p_r = R p_l + T``).
        T_m: (3,) translation, right <- left, m (``-R @ T_m`` is the right camera centre).
        source: where it came from, for messages.
        R1, R2, P1, P2, Q: rectification as ``cv2.stereoRectify`` defines it (P2 and Q in
            pixels and metres). Computed when not given.
    """

    image_width_px: int
    image_height_px: int
    K1: FloatArray
    D1: FloatArray
    K2: FloatArray
    D2: FloatArray
    R: FloatArray
    T_m: FloatArray
    source: str = "<calibration>"
    R1: FloatArray | None = None
    R2: FloatArray | None = None
    P1: FloatArray | None = None
    P2: FloatArray | None = None
    Q: FloatArray | None = None
    _ideal: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        s = self.source
        for name in ("image_width_px", "image_height_px"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or not 16 <= int(v) <= 16384:
                raise CalibrationError(s, name, "an image size in pixels (16-16384)", v)
        set_ = object.__setattr__
        set_(self, "K1", _camera_matrix(s, "K1", self.K1))
        set_(self, "K2", _camera_matrix(s, "K2", self.K2))
        set_(self, "D1", _distortion(s, "D1", self.D1))
        set_(self, "D2", _distortion(s, "D2", self.D2))
        set_(self, "R", _rotation(s, "R", self.R))
        T = _matrix(s, "T", np.asarray(self.T_m, dtype=np.float64).reshape(-1), (3,))
        set_(self, "T_m", T)
        b = float(np.linalg.norm(T))
        lo, hi = BASELINE_RANGE_M
        if not lo <= b <= hi:
            hint = ""
            if b > hi and lo <= b * 1e-3 <= hi:
                hint = " (T looks like millimetres: declare the translation unit as mm)"
            elif b < lo and lo <= b * 1e3 <= hi:
                hint = " (T looks like metres read as millimetres: declare it as m)"
            raise CalibrationError(
                s, "T", f"a baseline of {lo * 1e3:g}-{hi * 1e3:g} mm", f"{b * 1e3:g} mm{hint}"
            )
        given = [self.R1, self.R2, self.P1, self.P2, self.Q]
        if all(g is None for g in given):
            R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
                self.K1,
                self.D1,
                self.K2,
                self.D2,
                (int(self.image_width_px), int(self.image_height_px)),
                self.R,
                T.reshape(3, 1),
                flags=cv2.CALIB_ZERO_DISPARITY,
                alpha=0.0,
            )
        elif any(g is None for g in given):
            missing = [
                n for n, g in zip(("R1", "R2", "P1", "P2", "Q"), given, strict=True) if g is None
            ]
            raise CalibrationError(s, ",".join(missing), "all of R1 R2 P1 P2 Q or none", "some")
        else:
            R1, R2, P1, P2, Q = given  # type: ignore[assignment]
        set_(self, "R1", _rotation(s, "R1", R1))
        set_(self, "R2", _rotation(s, "R2", R2))
        set_(self, "P1", _matrix(s, "P1", P1, (3, 4)))
        set_(self, "P2", _matrix(s, "P2", P2, (3, 4)))
        set_(self, "Q", _matrix(s, "Q", Q, (4, 4)))
        assert self.P1 is not None and self.P2 is not None  # narrowing for mypy, set just above
        if self.P1[0, 0] <= 0 or abs(self.P2[0, 3]) <= 0:
            raise CalibrationError(s, "P1/P2", "a positive focal length and a baseline", "zero")
        if abs(self.P2[1, 3]) > 1e-6 * abs(self.P2[0, 3]):
            raise CalibrationError(
                s, "P2", "a horizontal stereo rectification (P2[1,3] = 0)", self.P2[1, 3]
            )
        # Distortion-free cameras whose rectification is the identity skip OpenCV's iterations.
        ideal = all(
            not np.any(D) and np.allclose(Rr, np.eye(3), atol=1e-12) and np.allclose(P[:, :3], K)
            for K, D, Rr, P in (
                (self.K1, self.D1, R1, self.P1),
                (self.K2, self.D2, R2, self.P2),
            )
        )
        set_(self, "_ideal", bool(ideal))

    # ------------------------------------------------------------------ constructors

    @staticmethod
    def from_rig(rig: StereoRigConfig) -> StereoCalibration:
        """The ideal, distortion-free calibration of the configured rig (shared with the sim)."""
        K = rig.K
        T_lr = rig.T_left_right()  # T_cam_left_cam_right: right centre at +b along left x
        R = T_lr.rotation.T
        T = -R @ T_lr.translation_m
        return StereoCalibration(
            rig.image_width_px,
            rig.image_height_px,
            K,
            np.zeros(5),
            K.copy(),
            np.zeros(5),
            R,
            T,
            source="rig config",
        )

    def scaled(self, factor: float) -> StereoCalibration:
        """The same rig imaged at ``factor`` times the resolution (for fast rendered tests)."""
        if not 0.01 <= factor <= 4.0:
            raise ValueError(f"scale factor: expected 0.01-4, found {factor}")
        S = np.diag([factor, factor, 1.0])

        def sk(K: FloatArray) -> FloatArray:
            out = S @ K
            out[0, 2] = (K[0, 2] + 0.5) * factor - 0.5
            out[1, 2] = (K[1, 2] + 0.5) * factor - 0.5
            return out

        return StereoCalibration(
            round(self.image_width_px * factor),
            round(self.image_height_px * factor),
            sk(self.K1),
            self.D1,
            sk(self.K2),
            self.D2,
            self.R,
            self.T_m,
            source=f"{self.source} x{factor:g}",
        )

    # ------------------------------------------------------------------ rectified geometry

    @property
    def _p1(self) -> FloatArray:
        assert self.P1 is not None  # set in __post_init__
        return self.P1

    @property
    def _p2(self) -> FloatArray:
        assert self.P2 is not None  # set in __post_init__
        return self.P2

    @property
    def focal_px(self) -> float:
        """Rectified focal length f (x), px."""
        return float(self._p1[0, 0])

    @property
    def focal_y_px(self) -> float:
        """Rectified focal length f (y), px."""
        return float(self._p1[1, 1])

    @property
    def baseline_m(self) -> float:
        """Rectified baseline b, m (from P2: ``P2[0, 3] = -f b``)."""
        return float(-self._p2[0, 3] / self._p2[0, 0])

    @property
    def cx1_px(self) -> float:
        """Left rectified principal point x, px."""
        return float(self._p1[0, 2])

    @property
    def cx2_px(self) -> float:
        """Right rectified principal point x, px."""
        return float(self._p2[0, 2])

    @property
    def cy_px(self) -> float:
        """Rectified principal point y (shared), px."""
        return float(self._p1[1, 2])

    def disparity_px(self, depth_m: float | FloatArray) -> FloatArray:
        """Disparity ``x_l - x_r`` (rectified, px) of a point at ``depth_m`` (Z along the axis)."""
        return np.asarray(
            self.focal_px * self.baseline_m / np.asarray(depth_m, dtype=np.float64)
            + (self.cx1_px - self.cx2_px)
        )

    def depth_m(self, disparity_px: float | FloatArray) -> FloatArray:
        """Depth Z (m) from a rectified disparity (px); inverse of ``disparity_px``."""
        d = np.asarray(disparity_px, dtype=np.float64) - (self.cx1_px - self.cx2_px)
        return np.asarray(self.focal_px * self.baseline_m / d)

    def _camera(self, camera: Frame) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        if camera == Frame.CAM_LEFT_OPTICAL:
            assert self.R1 is not None
            return self.K1, self.D1, self.R1, self._p1
        if camera == Frame.CAM_RIGHT_OPTICAL:
            assert self.R2 is not None
            return self.K2, self.D2, self.R2, self._p2
        raise ValueError(f"camera: expected cam_left_optical or cam_right_optical, found {camera}")

    def rectify_points(self, points_px: FloatArray, camera: Frame) -> FloatArray:
        """Raw pixels (n, 2) of one camera -> rectified pixels (n, 2) of that camera's view."""
        pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        K, D, Rr, P = self._camera(camera)
        if self._ideal:  # identity rectification, no distortion: skip OpenCV's iterations
            return pts.copy()
        out = cv2.undistortPoints(pts.reshape(-1, 1, 2), K, D, R=Rr, P=P)
        return np.asarray(out.reshape(-1, 2), dtype=np.float64)

    def unrectify_points(self, points_px: FloatArray, camera: Frame) -> FloatArray:
        """Rectified pixels (n, 2) -> raw (distorted) pixels (n, 2) of that camera."""
        pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        K, D, Rr, P = self._camera(camera)
        if self._ideal:
            return pts.copy()
        rays = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(P[:, :3]).T
        rays = rays @ Rr  # rotate rectified rays back into the camera: Rr^T r
        out, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
        return np.asarray(out.reshape(-1, 2), dtype=np.float64)

    def rectify_boxes(self, xyxy_px: FloatArray, camera: Frame) -> FloatArray:
        """Raw boxes (n, 4) -> axis-aligned rectified boxes (n, 4) bounding 8 edge samples."""
        b = np.asarray(xyxy_px, dtype=np.float64).reshape(-1, 4)
        if self._ideal or len(b) == 0:
            return b.copy()
        xm = 0.5 * (b[:, 0] + b[:, 2])
        ym = 0.5 * (b[:, 1] + b[:, 3])
        xs = np.stack([b[:, 0], xm, b[:, 2], b[:, 2], b[:, 2], xm, b[:, 0], b[:, 0]], axis=1)
        ys = np.stack([b[:, 1], b[:, 1], b[:, 1], ym, b[:, 3], b[:, 3], b[:, 3], ym], axis=1)
        r = self.rectify_points(np.stack([xs, ys], axis=-1).reshape(-1, 2), camera)
        r = r.reshape(-1, 8, 2)
        return np.column_stack(
            [r[..., 0].min(1), r[..., 1].min(1), r[..., 0].max(1), r[..., 1].max(1)]
        )

    def rectified_patch(
        self, image: np.ndarray, camera: Frame, x0_px: float, y0_px: float, w_px: int, h_px: int
    ) -> np.ndarray:
        """The rectified view's region ``[x0, x0+w) x [y0, y0+h)`` sampled from a raw image.

        Only the region's pixels are remapped (bilinear), so the cost scales with the region,
        not the frame. Pixels that fall outside the raw image read as 0.
        """
        if self._ideal and float(x0_px).is_integer() and float(y0_px).is_integer():
            return _slice_patch(image, int(x0_px), int(y0_px), int(w_px), int(h_px))
        if self._ideal:
            xs = np.arange(w_px, dtype=np.float32) + np.float32(x0_px)
            ys = np.arange(h_px, dtype=np.float32) + np.float32(y0_px)
            mx, my = np.meshgrid(xs, ys)
        else:
            # The distortion map is smooth: evaluate it on a grid every ~8 px and interpolate
            # bilinearly (separable matrices), which is exact at the nodes and ~0.01 px between.
            nx, ny = (
                max(2, int(np.ceil((w_px - 1) / 8)) + 1),
                max(2, int(np.ceil((h_px - 1) / 8)) + 1),
            )
            gx = np.linspace(0.0, w_px - 1.0, nx)
            gy = np.linspace(0.0, h_px - 1.0, ny)
            nodes = np.stack(np.meshgrid(gx + x0_px, gy + y0_px), axis=-1).reshape(-1, 2)
            raw = self.unrectify_points(nodes, camera).reshape(ny, nx, 2)
            Ax = _interp_matrix(np.arange(w_px, dtype=np.float64), gx)
            Ay = _interp_matrix(np.arange(h_px, dtype=np.float64), gy)
            mx = (Ay @ raw[..., 0] @ Ax.T).astype(np.float32)
            my = (Ay @ raw[..., 1] @ Ax.T).astype(np.float32)
        return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def rectified_to_left_optical(self) -> FloatArray:
        """(3, 3) rotation taking rectified-left-frame vectors into the left optical frame."""
        assert self.R1 is not None
        return self.R1.T

    # ------------------------------------------------------------------ projection (sim, tests)

    def project(self, points_left_m: FloatArray, camera: Frame) -> FloatArray:
        """Raw pixels (n, 2) of left-optical points (n, 3) in one camera (with distortion)."""
        p = np.asarray(points_left_m, dtype=np.float64).reshape(-1, 3)
        if camera == Frame.CAM_RIGHT_OPTICAL:
            p = p @ self.R.T + self.T_m
            K, D = self.K2, self.D2
        else:
            K, D = self.K1, self.D1
        if not np.any(D):
            uvw = p @ K.T
            return np.asarray(uvw[:, :2] / uvw[:, 2:3])
        out, _ = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
        return np.asarray(out.reshape(-1, 2), dtype=np.float64)

    def summary(self) -> dict[str, Any]:
        """Numbers ``fishaware calib check`` prints: size, focals, baseline, disparity vs range."""
        ranges = np.array([0.5, 1.0, 2.0, 4.0])
        d = self.disparity_px(ranges)
        dz = ranges**2 / (self.focal_px * self.baseline_m)
        return {
            "source": self.source,
            "image_size_px": (int(self.image_width_px), int(self.image_height_px)),
            "focal_left_px": (float(self.K1[0, 0]), float(self.K1[1, 1])),
            "focal_right_px": (float(self.K2[0, 0]), float(self.K2[1, 1])),
            "focal_rectified_px": self.focal_px,
            "baseline_mm": self.baseline_m * 1e3,
            "principal_rectified_left_px": (self.cx1_px, self.cy_px),
            "principal_rectified_right_px": (self.cx2_px, float(self._p2[1, 2])),
            "distortion": bool(np.any(self.D1) or np.any(self.D2)),
            "range_m": ranges.tolist(),
            "disparity_px": d.tolist(),
            "depth_per_px_m": dz.tolist(),
        }

"""Rigid transforms (SE(3)) with frame labels, and the quaternion maths they need.

``T_a_b`` maps points expressed in frame ``b`` into frame ``a``: ``p_a = T_a_b.apply(p_b)``.
Composition checks the frames: ``T_a_b @ T_b_c`` is ``T_a_c``; ``T_a_b @ T_c_d`` raises.
Quaternions are Hamilton, scalar first ``(w, x, y, z)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fishaware.frames import FloatArray, Frame


def quat_to_matrix(q: NDArray[np.floating]) -> FloatArray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) ``(w, x, y, z)``."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: NDArray[np.floating]) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` from a rotation matrix (3, 3).

    Shepperd's method: pick the largest of the four diagonal combinations for stability.
    """
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    candidates = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    i = int(np.argmax(candidates))
    if i == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array(
            [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
        )
    elif i == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array(
            [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
        )
    elif i == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array(
            [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
        )
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array(
            [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
        )
    q = np.asarray(q / np.linalg.norm(q), dtype=np.float64)
    return q if q[0] >= 0 else -q


def quat_slerp(q0: NDArray[np.floating], q1: NDArray[np.floating], alpha: float) -> FloatArray:
    """SLERP between unit quaternions along the shortest arc, ``alpha`` in [0, 1]."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1 = -q1
        dot = -dot
    if dot > 0.9995:  # nearly parallel: normalised lerp avoids dividing by sin(~0)
        q: FloatArray = q0 + alpha * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    s = np.sin(theta)
    qs: FloatArray = (np.sin((1.0 - alpha) * theta) * q0 + np.sin(alpha * theta) * q1) / s
    return qs / np.linalg.norm(qs)


def rpy_to_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """Body-to-parent rotation for aerospace Z-Y-X Euler angles (yaw, pitch, then roll)."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(R: NDArray[np.floating]) -> tuple[float, float, float]:
    """Aerospace Z-Y-X Euler angles ``(roll, pitch, yaw)`` in rad from a rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(R[2, 1], R[2, 2]))
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    return roll, pitch, yaw


@dataclass(frozen=True, slots=True)
class Pose:
    """A rigid transform ``T_parent_child``: maps points in ``child`` into ``parent``.

    Attributes:
        rotation: (3, 3) rotation matrix, orthonormal with determinant +1.
        translation_m: (3,) position of the child origin in the parent frame, metres.
        parent: frame the transform maps into.
        child: frame the transform maps from.
    """

    rotation: FloatArray
    translation_m: FloatArray
    parent: Frame
    child: Frame

    def __post_init__(self) -> None:
        R = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation_m, dtype=np.float64).reshape(-1)
        if R.shape != (3, 3) or t.shape != (3,):
            raise ValueError(
                f"Pose needs rotation (3, 3) and translation_m (3,), found {R.shape} and {t.shape}"
            )
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise ValueError("Pose rotation and translation must be finite")
        err = float(np.max(np.abs(R @ R.T - np.eye(3))))
        if err > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError(f"Pose rotation is not a proper rotation (|R R^T - I| = {err:.2e})")
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation_m", t)

    @staticmethod
    def _trusted(R: FloatArray, t: FloatArray, parent: Frame, child: Frame) -> Pose:
        """Build without validation, for results of operations on already valid poses."""
        pose = object.__new__(Pose)
        object.__setattr__(pose, "rotation", R)
        object.__setattr__(pose, "translation_m", t)
        object.__setattr__(pose, "parent", parent)
        object.__setattr__(pose, "child", child)
        return pose

    @staticmethod
    def identity(parent: Frame, child: Frame) -> Pose:
        """The identity transform between two frames that coincide."""
        return Pose(np.eye(3), np.zeros(3), parent, child)

    @staticmethod
    def from_quat(
        q_wxyz: NDArray[np.floating] | list[float],
        translation_m: NDArray[np.floating] | list[float],
        parent: Frame,
        child: Frame,
    ) -> Pose:
        """Build from a quaternion ``(w, x, y, z)`` (normalised here) and a translation."""
        return Pose(quat_to_matrix(np.asarray(q_wxyz)), np.asarray(translation_m), parent, child)

    @staticmethod
    def from_rpy(
        roll_rad: float,
        pitch_rad: float,
        yaw_rad: float,
        translation_m: NDArray[np.floating] | list[float],
        parent: Frame,
        child: Frame,
    ) -> Pose:
        """Build from aerospace Z-Y-X Euler angles and a translation."""
        return Pose(
            rpy_to_matrix(roll_rad, pitch_rad, yaw_rad), np.asarray(translation_m), parent, child
        )

    @property
    def quat_wxyz(self) -> FloatArray:
        """Rotation as a unit quaternion ``(w, x, y, z)`` with ``w >= 0``."""
        return matrix_to_quat(self.rotation)

    @property
    def rpy_rad(self) -> tuple[float, float, float]:
        """Rotation as aerospace Euler angles ``(roll, pitch, yaw)``."""
        return matrix_to_rpy(self.rotation)

    @property
    def matrix(self) -> FloatArray:
        """Homogeneous (4, 4) matrix."""
        M = np.eye(4)
        M[:3, :3] = self.rotation
        M[:3, 3] = self.translation_m
        return M

    def __matmul__(self, other: Pose) -> Pose:
        """Compose ``T_a_b @ T_b_c -> T_a_c``; raises ``ValueError`` if the frames do not chain."""
        if self.child != other.parent:
            raise ValueError(
                f"cannot compose T_{self.parent.value}_{self.child.value} with "
                f"T_{other.parent.value}_{other.child.value}: {self.child.value} != "
                f"{other.parent.value}"
            )
        return Pose._trusted(
            self.rotation @ other.rotation,
            self.rotation @ other.translation_m + self.translation_m,
            self.parent,
            other.child,
        )

    def inverse(self) -> Pose:
        """``T_b_a`` from ``T_a_b``."""
        Rt = self.rotation.T
        return Pose._trusted(Rt, -Rt @ self.translation_m, self.child, self.parent)

    def apply(self, points_m: NDArray[np.floating]) -> FloatArray:
        """Map points (n, 3) or (3,) from ``child`` into ``parent``."""
        p = np.asarray(points_m, dtype=np.float64)
        if p.shape[-1] != 3:
            raise ValueError(f"Pose.apply expects points of shape (n, 3), found {p.shape}")
        return p @ self.rotation.T + self.translation_m

    def rotate(self, vectors: NDArray[np.floating]) -> FloatArray:
        """Rotate free vectors (n, 3) or (3,) from ``child`` axes into ``parent`` axes."""
        v = np.asarray(vectors, dtype=np.float64)
        if v.shape[-1] != 3:
            raise ValueError(f"Pose.rotate expects vectors of shape (n, 3), found {v.shape}")
        return v @ self.rotation.T

    def rotate_cov(self, cov: NDArray[np.floating]) -> FloatArray:
        """Rotate covariances (n, 3, 3) or (3, 3) from ``child`` axes into ``parent`` axes."""
        c = np.asarray(cov, dtype=np.float64)
        return self.rotation @ c @ self.rotation.T

    def interpolate(self, other: Pose, alpha: float) -> Pose:
        """Pose a fraction ``alpha`` of the way to ``other``: SLERP rotation, linear translation."""
        if (self.parent, self.child) != (other.parent, other.child):
            raise ValueError("can only interpolate poses between the same pair of frames")
        q = quat_slerp(self.quat_wxyz, other.quat_wxyz, alpha)
        t = (1.0 - alpha) * self.translation_m + alpha * other.translation_m
        return Pose._trusted(quat_to_matrix(q), t, self.parent, self.child)

    def with_frames(self, parent: Frame, child: Frame) -> Pose:
        """The same numbers relabelled (for conventions that share axes, e.g. calibration)."""
        return Pose(self.rotation, self.translation_m, parent, child)

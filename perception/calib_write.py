"""Writing a stereo calibration as OpenCV ``stereo_calib`` YAML and as a ROS ``camera_info`` pair.

The readers are in ``perception.calib_io``; these writers produce what they read (and what the
tools the formats come from write), so a calibration made here loads back to the same numbers:

- ``save_opencv``: ``intrinsics.yml`` (``M1 D1 M2 D2`` and the image size) and
  ``extrinsics.yml`` (``R T R1 R2 P1 P2 Q``), ``T`` in millimetres or metres as a checkerboard
  measured in that unit gives it. OpenCV's sample writes no unit, and neither does this: the
  reader infers it from the baseline, or is told with ``--translation-unit``.
- ``save_ros_pair``: ``left.yaml`` and ``right.yaml`` as ``camera_calibration`` writes them,
  the baseline in the right projection matrix (``P[0,3] = -fx b``, metres).

``python -m perception.calib_write OUT_DIR [--scale S]`` writes the default rig's calibration
(``fishaware.rig.StereoRigConfig``) in all three formats: ``OUT_DIR/opencv/``,
``OUT_DIR/ros/`` and ``OUT_DIR/fishaware.yaml``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from fishaware.rig import StereoRigConfig
from perception.calib_io import save_project
from perception.calibration import UNIT_SCALE_M, StereoCalibration


def save_opencv(
    calib: StereoCalibration,
    intrinsics: str | Path,
    extrinsics: str | Path,
    translation_unit: str = "mm",
) -> tuple[Path, Path]:
    """Write ``calib`` as OpenCV ``stereo_calib`` output, ``T`` (and ``P2``, ``Q``) in that unit.

    Returns the two paths. Existing files are refused (``FileExistsError``): a calibration is
    never overwritten.
    """
    if translation_unit not in UNIT_SCALE_M:
        raise ValueError(
            f"translation_unit: expected one of {sorted(UNIT_SCALE_M)}, found {translation_unit!r}"
        )
    ip, ep = Path(intrinsics), Path(extrinsics)
    _refuse_existing(ip, ep)
    per_m = 1.0 / UNIT_SCALE_M[translation_unit]  # file units per metre
    assert calib.P2 is not None and calib.Q is not None  # set by StereoCalibration itself
    P2 = calib.P2.copy()
    P2[:, 3] *= per_m
    Q = calib.Q.copy()
    Q[3, :] /= per_m
    _write_storage(
        ip,
        {
            "image_width": int(calib.image_width_px),
            "image_height": int(calib.image_height_px),
            "M1": calib.K1,
            "D1": calib.D1.reshape(1, -1),
            "M2": calib.K2,
            "D2": calib.D2.reshape(1, -1),
        },
    )
    _write_storage(
        ep,
        {
            "R": calib.R,
            "T": calib.T_m.reshape(3, 1) * per_m,
            "R1": calib.R1,
            "R2": calib.R2,
            "P1": calib.P1,
            "P2": P2,
            "Q": Q,
        },
    )
    return ip, ep


def save_ros_pair(
    calib: StereoCalibration, left: str | Path, right: str | Path
) -> tuple[Path, Path]:
    """Write ``calib`` as a left and a right ROS ``camera_info`` YAML (metres, plumb_bob)."""
    lp, rp = Path(left), Path(right)
    _refuse_existing(lp, rp)
    for path, name, K, D, Rr, P in (
        (lp, "left", calib.K1, calib.D1, calib.R1, calib.P1),
        (rp, "right", calib.K2, calib.D2, calib.R2, calib.P2),
    ):
        assert Rr is not None and P is not None  # set by StereoCalibration itself
        if D.size not in (5, 8):
            raise ValueError(
                f"{path}: distortion_coefficients: expected 5 (plumb_bob) or 8 "
                f"(rational_polynomial) values, found {D.size}"
            )
        data = {
            "image_width": int(calib.image_width_px),
            "image_height": int(calib.image_height_px),
            "camera_name": name,
            "camera_matrix": _ros_matrix(K),
            "distortion_model": "plumb_bob" if D.size == 5 else "rational_polynomial",
            "distortion_coefficients": _ros_matrix(D.reshape(1, -1)),
            "rectification_matrix": _ros_matrix(Rr),
            "projection_matrix": _ros_matrix(P),
        }
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return lp, rp


def _refuse_existing(*paths: Path) -> None:
    for p in paths:
        if p.exists():
            raise FileExistsError(
                f"{p}: expected a new file, found one already (never overwritten)"
            )


def _write_storage(path: Path, items: dict[str, Any]) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
    try:
        for key, value in items.items():
            fs.write(key, value)
    finally:
        fs.release()


def _ros_matrix(m: np.ndarray) -> dict[str, Any]:
    return {"rows": int(m.shape[0]), "cols": int(m.shape[1]), "data": m.ravel().tolist()}


def write_all(calib: StereoCalibration, out_dir: Path) -> list[Path]:
    """``calib`` in the three formats under ``out_dir`` (see the module docstring)."""
    (out_dir / "opencv").mkdir(parents=True, exist_ok=True)
    (out_dir / "ros").mkdir(parents=True, exist_ok=True)
    project = out_dir / "fishaware.yaml"
    _refuse_existing(project)
    paths = [
        *save_opencv(calib, out_dir / "opencv/intrinsics.yml", out_dir / "opencv/extrinsics.yml"),
        *save_ros_pair(calib, out_dir / "ros/left.yaml", out_dir / "ros/right.yaml"),
    ]
    save_project(calib, project)
    return [*paths, project]


def main(argv: list[str] | None = None) -> int:
    """``python -m perception.calib_write OUT_DIR [--scale S]``: the default rig's calibration."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path, help="folder to write opencv/, ros/ and fishaware.yaml into")
    ap.add_argument("--scale", type=float, default=1.0, help="resolution x 1920x1200")
    a = ap.parse_args(argv)
    calib = StereoCalibration.from_rig(StereoRigConfig())
    if a.scale != 1.0:
        calib = calib.scaled(a.scale)
    try:
        paths = write_all(calib, a.out)
    except FileExistsError as exc:
        print(f"calib_write: {exc}", file=sys.stderr)
        return 1
    for p in paths:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

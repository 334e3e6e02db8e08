"""``fishaware calib check FILE...``: load a stereo calibration, print its summary, validate it."""

from __future__ import annotations

import argparse
import sys

from perception.calib_io import load_calibration
from perception.calibration import CalibrationError


def parse_size(text: str) -> tuple[int, int]:
    """``1920x1200`` -> (1920, 1200)."""
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, found {text!r}") from None


def add_calibration_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every command that reads a calibration takes."""
    parser.add_argument(
        "--translation-unit",
        choices=("m", "mm"),
        default=None,
        help="unit of T in OpenCV files (inferred when only one unit gives a 10-1000 mm "
        "baseline; ROS files are in m, ours declare it)",
    )
    parser.add_argument(
        "--image-size", type=parse_size, default=None, help="WxH when the files do not say"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``fishaware calib``."""
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    check = sub.add_parser("check", help="print the calibration's summary; non-zero if invalid")
    check.add_argument(
        "files",
        nargs="+",
        help="project YAML | OpenCV intrinsics.yml extrinsics.yml | ROS left.yaml right.yaml",
    )
    add_calibration_arguments(check)


def run(args: argparse.Namespace) -> int:
    """Print the summary of ``args.files``; 1 (and the reason) when they are invalid."""
    try:
        calib = load_calibration(args.files, args.translation_unit, args.image_size)
    except CalibrationError as exc:
        print(f"invalid calibration: {exc}", file=sys.stderr)
        return 1
    s = calib.summary()
    w, h = s["image_size_px"]
    print(f"calibration: {s['source']}")
    print(f"  image size            {w} x {h} px")
    print(f"  focal left  (fx, fy)  {s['focal_left_px'][0]:.2f}, {s['focal_left_px'][1]:.2f} px")
    print(f"  focal right (fx, fy)  {s['focal_right_px'][0]:.2f}, {s['focal_right_px'][1]:.2f} px")
    print(f"  rectified focal       {s['focal_rectified_px']:.2f} px")
    print(f"  baseline              {s['baseline_mm']:.2f} mm")
    lx, ly = s["principal_rectified_left_px"]
    rx, ry = s["principal_rectified_right_px"]
    print(f"  rectified principal   left ({lx:.2f}, {ly:.2f}) px, right ({rx:.2f}, {ry:.2f}) px")
    print(f"  lens distortion       {'yes' if s['distortion'] else 'none'}")
    print("  range_m  disparity_px  depth_per_px_of_disparity_m")
    for r, d, dz in zip(s["range_m"], s["disparity_px"], s["depth_per_px_m"], strict=True):
        print(f"  {r:7.2f}  {d:12.2f}  {dz:27.4f}")
    return 0

"""Test doubles for the ROS graph tests: synthetic stereo images and a detector for them.

The images carry bright rectangles ("fins") on a dark background with a known disparity, so the
range the graph reports can be checked against ``f b / d``. ``BlobDetector`` finds them by
thresholding (it stands in for the user's fin model in a test; it is not a fish detector).
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from fishaware.types import Detections

WIDTH_PX, HEIGHT_PX = 640, 400
ROOT = Path(__file__).resolve().parents[2]


def ros_env():
    """The environment for a graph subprocess: this run's ROS domain, loopback discovery."""
    env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(ROOT)
    return env


def small_config(path, **sections):
    """The shipped default config at 640x400 (no perception section), sections updated."""
    base = yaml.safe_load((ROOT / "fishaware/config/default.yaml").read_text())
    base["rig"].update(image_width_px=WIDTH_PX, image_height_px=HEIGHT_PX)
    base.pop("perception", None)
    for name, values in sections.items():
        base.setdefault(name, {}).update(values)
    path.write_text(yaml.safe_dump(base))
    return path


def start_launch(*args):
    """``fishaware ros launch ARGS`` in its own process (stdout+stderr captured as text)."""
    return subprocess.Popen(
        [sys.executable, "-m", "fishaware.cli", "ros", "launch", *args],
        cwd=ROOT, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip


def stop_launch(proc, timeout_s=10.0):
    """One SIGINT; returns (exit code, seconds to exit, output). Kills it if it hangs."""
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        return None, time.monotonic() - t0, out
    return proc.returncode, time.monotonic() - t0, out


def wait_for(node, condition, timeout_s):
    """Spin ``node`` until ``condition()`` or the timeout; returns ``condition()``."""
    import rclpy

    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not condition():
        rclpy.spin_once(node, timeout_sec=0.05)
    return condition()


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


def stereo_pair(disparity_px: float, u_px: float = 320.0, v_px: float = 200.0, size_px: int = 40):
    """Left and right images of one textured rectangle at ``disparity_px``.

    40 px keeps the span the rectangle implies at ``f b / d`` (0.048-0.14 m for the graph
    test's 12-35 px) inside the stereo association's fin-span prior (0.088 m, x/÷ 2): a
    rectangle outside it is refused as a wrong pair.
    """
    rng = np.random.default_rng(int(disparity_px * 100))
    texture = rng.integers(150, 255, (size_px, size_px, 3), dtype=np.uint8)
    imgs = []
    for shift in (0.0, disparity_px):
        img = np.full((HEIGHT_PX, WIDTH_PX, 3), 20, np.uint8)
        x0, y0 = round(u_px - shift - size_px / 2), round(v_px - size_px / 2)
        img[y0 : y0 + size_px, x0 : x0 + size_px] = texture
        imgs.append(img)
    return imgs[0], imgs[1]

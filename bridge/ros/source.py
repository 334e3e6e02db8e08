"""Stereo frames from a recording: two videos, one side-by-side video, or an image folder.

This is the reading half of the paper's VideoSimulator (no rclpy here; ``source_node``
publishes what it reads). Stamps are ``start_s + index / fps``: the recording's own timeline,
which the source node also publishes on ``/clock`` so the graph runs on sim time.

Image folders: ``left/`` and ``right/`` subfolders with files that sort into the same order,
or files named ``*left*`` / ``*right*`` side by side, or single side-by-side images.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from fishaware.types import StereoFrame

SourceKind = Literal["video_pair", "side_by_side", "folder"]
_IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_EXT)


def _read(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: expected a readable image, found none")
    return np.ascontiguousarray(img[:, :, :3] if img.ndim == 3 else img)


class StereoSource:
    """Iterates ``StereoFrame``s from a recording.

    Args:
        path: a side-by-side video, an image folder, or the left video (``right_path`` given).
        right_path: the right camera's video for a video pair.
        fps: frame rate for the stamps, Hz.
        start_s: stamp of the first frame, s.
    """

    def __init__(
        self,
        path: str | Path,
        right_path: str | Path | None = None,
        fps: float = 25.0,
        start_s: float = 0.0,
    ) -> None:
        self.path = Path(path)
        self.right_path = None if right_path is None else Path(right_path)
        if not self.path.exists():
            raise FileNotFoundError(
                f"stereo source {self.path}: expected a video or folder, found nothing"
            )
        if not fps > 0:
            raise ValueError(f"stereo source {self.path}: fps: expected > 0, found {fps}")
        self.fps = fps
        self.start_s = start_s
        self.kind: SourceKind = (
            "folder" if self.path.is_dir() else "video_pair" if right_path else "side_by_side"
        )
        if self.kind == "folder":
            self._pairs = self._folder_pairs()

    def _folder_pairs(self) -> list[tuple[Path, Path | None]]:
        left_dir, right_dir = self.path / "left", self.path / "right"
        if left_dir.is_dir() and right_dir.is_dir():
            lefts, rights = _images(left_dir), _images(right_dir)
            if len(lefts) != len(rights):
                raise ValueError(
                    f"{self.path}: expected as many right images as left ({len(lefts)}), "
                    f"found {len(rights)}"
                )
            return list(zip(lefts, rights, strict=True))
        files = _images(self.path)
        lefts = [p for p in files if "left" in p.name.lower()]
        rights = [p for p in files if "right" in p.name.lower()]
        if lefts and len(lefts) == len(rights):
            return list(zip(lefts, rights, strict=True))
        if not files:
            raise ValueError(f"{self.path}: expected images ({', '.join(_IMAGE_EXT)}), found none")
        return [(p, None) for p in files]  # side-by-side images

    def __len__(self) -> int:
        if self.kind == "folder":
            return len(self._pairs)
        cap = cv2.VideoCapture(str(self.path))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
        return n

    def __iter__(self) -> Iterator[StereoFrame]:
        if self.kind == "folder":
            for i, (lp, rp) in enumerate(self._pairs):
                t = self.start_s + i / self.fps
                if rp is None:
                    yield StereoFrame.from_side_by_side(_read(lp), t, i)
                else:
                    yield StereoFrame(t, _read(lp), _read(rp), i)
            return
        left = cv2.VideoCapture(str(self.path))
        if not left.isOpened():
            raise ValueError(f"{self.path}: expected a video OpenCV can open, found none")
        right = None
        if self.kind == "video_pair":
            right = cv2.VideoCapture(str(self.right_path))
            if not right.isOpened():
                raise ValueError(f"{self.right_path}: expected a video OpenCV can open, found none")
        i = 0
        try:
            while True:
                ok, img = left.read()
                if not ok:
                    return
                t = self.start_s + i / self.fps
                left_img: NDArray[np.uint8] = np.asarray(img, dtype=np.uint8)
                if right is None:
                    yield StereoFrame.from_side_by_side(left_img, t, i)
                else:
                    ok_r, img_r = right.read()
                    right_img = np.asarray(img_r, dtype=np.uint8) if ok_r else None
                    yield StereoFrame(t, left_img, right_img, i)
                i += 1
        finally:
            left.release()
            if right is not None:
                right.release()

"""Camera sources for ``fishaware run``: video files, devices, image folders, GStreamer pipelines.

A source hands out raw stereo pairs one at a time (``read()``), unstamped: the live observation
source (``bridge.live_source``) stamps each pair on the runtime's clock the moment it is read.
``SOURCE`` strings are classified by ``open_camera``:

- a string with ``!`` (``videotestsrc ! videoconvert ! appsink``): a GStreamer pipeline (needs
  an OpenCV built with GStreamer; ``gstreamer_available()`` says whether this one is);
- ``/dev/videoN`` or an integer index: a capture device;
- a directory: an image folder, ``left/`` + ``right/`` subfolders or side-by-side images, in
  natural name order (``f2`` before ``f10``), with an optional ``stamps.csv``;
- a file: a video file (the paper's 3840x1200 side-by-side AVI).

Single captures are split side by side (left half, right half); ``--camera-right`` names a
second file, device or pipeline for the right camera instead.

Files and folders are recordings: they are *paced* (``paced = True``), i.e. the reader delivers
frame ``i`` at its own time (``i / fps``, or ``stamps.csv``) after the first, so the loop sees
real time, and they may loop. Devices and pipelines deliver frames as the hardware does.
Every failure is a ``SourceError`` naming the source, what was expected and what was found.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.offline import IMAGE_SUFFIXES, SourceError

Image = NDArray[np.uint8]

__all__ = [
    "CaptureSource",
    "FrameSource",
    "ImageFolderSource",
    "RawFrame",
    "SourceError",
    "gstreamer_available",
    "natural_key",
    "open_camera",
    "split_side_by_side",
]


@dataclass(frozen=True, slots=True)
class RawFrame:
    """One stereo pair as read, before it is stamped.

    Attributes:
        left: (H, W, 3) or (H, W) uint8 image of the left (reference) camera.
        right: the right camera's image, same shape.
        index: frame number within the source (restarts when a recording loops).
        source_stamp_s: the frame's own time in a recording, s (``index / fps`` or
            ``stamps.csv``); None for devices and pipelines.
    """

    left: Image
    right: Image
    index: int
    source_stamp_s: float | None


class FrameSource(Protocol):
    """Anything ``LiveObservationSource`` can read stereo pairs from."""

    name: str
    paced: bool
    fps: float

    def read(self) -> RawFrame | None:
        """The next pair; None at the end of a recording (or a failed device read)."""
        ...

    def close(self) -> None:
        """Release the camera or files."""
        ...


def gstreamer_available() -> bool:
    """Whether this OpenCV build has the GStreamer video backend (``cv2.getBuildInformation``)."""
    m = re.search(r"GStreamer:\s*(\S+)", cv2.getBuildInformation())
    return m is not None and m.group(1).upper().startswith("YES")


def natural_key(name: str) -> tuple[Any, ...]:
    """Sort key that orders embedded numbers by value: ``f2.png`` before ``f10.png``."""
    return tuple(int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name))


def split_side_by_side(image: Image, name: str) -> tuple[Image, Image]:
    """Left and right halves of a side-by-side frame (the paper's 3840x1200 AVI).

    Raises:
        SourceError: when the width is odd (not a side-by-side pair).
    """
    if image.ndim not in (2, 3) or image.shape[1] % 2:
        raise SourceError(
            f"camera {name}: expected side-by-side frames of even width, found shape {image.shape}"
        )
    half = image.shape[1] // 2
    return np.ascontiguousarray(image[:, :half]), np.ascontiguousarray(image[:, half:])


def _check_size(name: str, left: Image, expected_size_px: tuple[int, int] | None) -> None:
    if expected_size_px is None:
        return
    w, h = left.shape[1], left.shape[0]
    if (w, h) != tuple(expected_size_px):
        raise SourceError(
            f"camera {name}: expected {expected_size_px[0]}x{expected_size_px[1]} images per "
            f"camera (the calibration's size), found {w}x{h}"
        )


class CaptureSource:
    """Frames from ``cv2.VideoCapture``: a video file, a device or a GStreamer pipeline.

    Args:
        target: what ``cv2.VideoCapture`` opens (path, device index, pipeline string).
        name: the SOURCE as the user wrote it (for messages).
        right: a second capture for the right camera, or None for side-by-side frames.
        right_name: its SOURCE string.
        api: the OpenCV backend (``cv2.CAP_ANY``, ``cv2.CAP_GSTREAMER``).
        paced: True for recordings (files).
        loop: restart a recording at its end instead of ending.
        fps: frame rate to assume when the capture does not report one, Hz.
        expected_size_px: (width, height) each camera's image must have, or None.
        request_size_px: (width, height) of the whole frame to ask a device for, or None.
    """

    def __init__(
        self,
        target: str | int,
        name: str,
        right: str | int | None = None,
        right_name: str | None = None,
        api: int = cv2.CAP_ANY,
        paced: bool = False,
        loop: bool = False,
        fps: float = 25.0,
        expected_size_px: tuple[int, int] | None = None,
        request_size_px: tuple[int, int] | None = None,
    ) -> None:
        self.name = name if right_name is None else f"{name} + {right_name}"
        self.paced = paced
        self.loop = loop
        self._targets = [(target, name)] + ([] if right is None else [(right, right_name or "")])
        self._api = api
        self._expected = expected_size_px
        self._request = request_size_px
        self._caps = [self._open(t, n) for t, n in self._targets]
        reported = self._caps[0].get(cv2.CAP_PROP_FPS)
        self.fps = float(reported) if reported and 0.5 < reported < 1000 else float(fps)
        self._index = 0
        self._checked = False

    def _open(self, target: str | int, name: str) -> Any:
        cap = cv2.VideoCapture(target, self._api)
        if not cap.isOpened():
            what = {
                cv2.CAP_GSTREAMER: "a GStreamer pipeline that starts (ends in appsink)",
            }.get(self._api, "a readable video file or capture device")
            cap.release()
            raise SourceError(f"camera {name}: expected {what}, found none that opens")
        if self._request is not None and not self.paced:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(self._request[0]))
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(self._request[1]))
        return cap

    def _rewind(self) -> bool:
        for cap in self._caps:
            if not cap.set(cv2.CAP_PROP_POS_FRAMES, 0):
                return False
        self._index = 0
        return True

    def _grab(self) -> list[Image] | None:
        images = []
        for cap in self._caps:
            ok, img = cap.read()
            if not ok or img is None:
                return None
            images.append(np.asarray(img, dtype=np.uint8))
        return images

    def read(self) -> RawFrame | None:
        """The next pair (None at the end of a file, or when a device read fails)."""
        images = self._grab()
        if images is None and self.loop and self.paced and self._index > 0 and self._rewind():
            images = self._grab()
        if images is None:
            return None
        if len(images) == 1:
            left, right = split_side_by_side(images[0], self.name)
        else:
            left, right = images
            if left.shape != right.shape:
                raise SourceError(
                    f"camera {self.name}: expected left and right frames of one size, found "
                    f"{left.shape} and {right.shape}"
                )
        if not self._checked:
            _check_size(self.name, left, self._expected)
            self._checked = True
        i = self._index
        self._index += 1
        return RawFrame(left, right, i, i / self.fps if self.paced else None)

    def close(self) -> None:
        """Release the capture(s)."""
        for cap in self._caps:
            cap.release()


class ImageFolderSource:
    """Stereo pairs from an image folder, in natural name order.

    Layouts: ``DIR/left/*`` and ``DIR/right/*`` paired by order (what ``fishaware perceive
    --images`` and the rendered recordings use), or ``DIR/*`` side-by-side images. An optional
    ``DIR/stamps.csv`` (``index,stamp_s``) gives each frame's time; otherwise ``index / fps``.
    """

    def __init__(
        self,
        folder: str | Path,
        fps: float = 25.0,
        loop: bool = False,
        expected_size_px: tuple[int, int] | None = None,
    ) -> None:
        d = Path(folder)
        self.name = str(d)
        self.paced = True
        self.loop = loop
        self._expected = expected_size_px
        self._checked = False
        if (d / "left").is_dir() or (d / "right").is_dir():
            self._left = _images(d / "left")
            self._right: list[Path] | None = _images(d / "right")
            if len(self._left) != len(self._right) or not self._left:
                raise SourceError(
                    f"camera {d}: expected as many images in left/ as in right/ (> 0), found "
                    f"{len(self._left)} and {len(self._right)}"
                )
        else:
            self._left, self._right = _images(d), None
            if not self._left:
                raise SourceError(
                    f"camera {d}: expected left/ and right/ subfolders or side-by-side images "
                    f"({', '.join(IMAGE_SUFFIXES)}), found no images"
                )
        self._stamps = _read_stamps(d / "stamps.csv", len(self._left))
        if self._stamps is not None and len(self._stamps) > 1:
            self.fps = float(
                (len(self._stamps) - 1) / max(self._stamps[-1] - self._stamps[0], 1e-9)
            )
        else:
            self.fps = float(fps)
        self._i = 0

    def __len__(self) -> int:
        return len(self._left)

    def _load(self, p: Path) -> Image:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise SourceError(
                f"camera {self.name}: expected an image in {p}, found unreadable data"
            )
        return np.asarray(img, dtype=np.uint8)

    def read(self) -> RawFrame | None:
        """The next pair; None after the last one (unless looping)."""
        if self._i >= len(self._left):
            if not self.loop:
                return None
            self._i = 0
        i = self._i
        self._i += 1
        if self._right is None:
            left, right = split_side_by_side(self._load(self._left[i]), self.name)
        else:
            left, right = self._load(self._left[i]), self._load(self._right[i])
            if left.shape != right.shape:
                raise SourceError(
                    f"camera {self.name}: expected {self._left[i].name} and "
                    f"{self._right[i].name} of one size, found {left.shape} and {right.shape}"
                )
        if not self._checked:
            _check_size(self.name, left, self._expected)
            self._checked = True
        stamp = float(self._stamps[i]) if self._stamps is not None else i / self.fps
        return RawFrame(left, right, i, stamp)

    def close(self) -> None:
        """Nothing to release."""


def _images(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    files = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=lambda p: natural_key(p.name))


def _read_stamps(path: Path, n: int) -> NDArray[np.float64] | None:
    if not path.is_file():
        return None
    by_index: dict[int, float] = {}
    with path.open(encoding="utf-8") as fh:
        for k, row in enumerate(csv.DictReader(fh)):
            try:
                by_index[int(row["index"])] = float(row["stamp_s"])
            except (KeyError, TypeError, ValueError):
                raise SourceError(
                    f"camera {path}: line {k + 2}: expected 'index,stamp_s' numbers, found {row}"
                ) from None
    if sorted(by_index) != list(range(n)):
        raise SourceError(
            f"camera {path}: expected one stamp for each of the {n} frames, found "
            f"{len(by_index)} rows"
        )
    stamps = np.array([by_index[i] for i in range(n)])
    if n > 1 and np.any(np.diff(stamps) <= 0):
        raise SourceError(f"camera {path}: expected increasing stamp_s, found a step back")
    return stamps


def _device(source: str) -> int | str | None:
    if source.isdigit():
        return int(source)
    if source.startswith("/dev/"):
        return source
    return None


def open_camera(
    source: str,
    right: str | None = None,
    fps: float = 25.0,
    loop: bool = False,
    expected_size_px: tuple[int, int] | None = None,
) -> FrameSource:
    """Open SOURCE (see the module table) as a stereo frame source.

    Args:
        source: the ``--camera`` string.
        right: the ``--camera-right`` string (a second file/device/pipeline), or None.
        fps: frame rate to assume when a recording does not state one, Hz.
        loop: recordings restart at their end.
        expected_size_px: (width, height) of each camera's image (the calibration's).

    Raises:
        SourceError: naming the source when it cannot be opened, or GStreamer is missing.
    """
    sbs = None
    if expected_size_px is not None:
        sbs = (expected_size_px[0] * (1 if right else 2), expected_size_px[1])
    if "!" in source or (right is not None and "!" in right):
        if not gstreamer_available():
            raise SourceError(
                f"camera {source!r}: expected an OpenCV build with GStreamer for a pipeline "
                "source, found none (cv2.getBuildInformation() says GStreamer: NO); use a "
                "device, a video file or an image folder, or install an OpenCV built with it"
            )
        return CaptureSource(
            source, source, right, right, cv2.CAP_GSTREAMER, False, False, fps, expected_size_px
        )
    dev = _device(source)
    if dev is not None:
        rdev = None if right is None else _device(right)
        if right is not None and rdev is None:
            raise SourceError(
                f"camera {right}: expected a device (/dev/videoN or an index) to pair with "
                f"device {source}, found another kind of source"
            )
        return CaptureSource(
            dev, source, rdev, right, cv2.CAP_ANY, False, False, fps, expected_size_px, sbs
        )
    p = Path(source)
    if p.is_dir():
        if right is not None:
            raise SourceError(
                f"camera {right}: an image folder holds both cameras (left/, right/); "
                "expected no --camera-right, found one"
            )
        return ImageFolderSource(p, fps, loop, expected_size_px)
    if p.is_file():
        if right is not None and not Path(right).is_file():
            raise SourceError(f"camera {right}: expected a video file, found no such file")
        return CaptureSource(
            str(p), source, right, right, cv2.CAP_ANY, True, loop, fps, expected_size_px
        )
    raise SourceError(
        f"camera {source}: expected a video file, an image folder, a device (/dev/videoN or an "
        "index) or a GStreamer pipeline (with '!'), found no such file or folder"
    )

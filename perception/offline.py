"""Offline processing of stereo recordings: frame sources, per-fish CSV, summary, annotated video.

Sources: a side-by-side video (the paper's 3840x1200 AVI), two videos (left, right), or an
image folder with ``left/`` and ``right/`` subfolders (sorted names, optional ``stamps.csv`` with
one ``index,stamp_s`` row per frame). Without stamps, frame ``i`` is at ``i / fps``. A source is
checked when it is opened (``open_side_by_side``, ``open_two_videos``, ``open_image_folder``:
the files exist, open and give a first frame), so a command can refuse bad input before it
writes anything.

Outputs (``--out DIR``): ``observations.csv`` (one row per fish per frame: position, range,
covariance, body length, ids), ``closest.csv`` (per-frame closest-fish distance),
``summary.json`` (mean +- sd of the per-frame minimum distance, as the paper's Table 2,
plus counts and rates) and ``annotated.mp4`` (each fin's box, id and 3D position, like the
paper's DepthPlotter).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np
from numpy.typing import NDArray

from fishaware.types import StereoFrame
from perception.runner import PerceptionResult

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class SourceError(ValueError):
    """A recording that cannot be read: names the path, what was expected and what was found."""


@dataclass(frozen=True, slots=True)
class Recording:
    """A stereo recording that was checked on opening: it exists, opens and has a first frame.

    Attributes:
        name: what the user passed (a path, or ``left + right``), for messages.
        image_size_px: (width, height) of one camera's image, px.
        frame_count: frames in the recording when cheaply known (None for some codecs).
    """

    name: str
    image_size_px: tuple[int, int]
    frame_count: int | None
    _frames: Callable[[float], Iterator[StereoFrame]]

    def frames(self, fps: float) -> Iterator[StereoFrame]:
        """The stereo frames in order; ``fps`` stamps frames when the recording has no rate."""
        return self._frames(fps)


def _open_video(path: Path) -> cv2.VideoCapture:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SourceError(f"{path}: expected a readable video, found none (missing or no codec)")
    return cap


def _probe_video(path: Path, what: str) -> tuple[NDArray[np.uint8], int | None]:
    """The first frame and the frame count of a video file, or a ``SourceError`` naming it."""
    if not path.is_file():
        found = "a folder" if path.is_dir() else "no such file"
        raise SourceError(f"{path}: expected {what}, found {found}")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise SourceError(f"{path}: expected {what}, found a file OpenCV cannot open as video")
        ok, img = cap.read()
        if not ok or img is None:
            raise SourceError(f"{path}: expected {what} with at least one frame, found none")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()
    return np.asarray(img, np.uint8), (n if n > 0 else None)


def open_side_by_side(path: str | Path) -> Recording:
    """A side-by-side stereo video (left half, right half), checked."""
    p = Path(path)
    first, n = _probe_video(p, "a side-by-side stereo video (left | right)")
    if first.shape[1] % 2:
        raise SourceError(
            f"{p}: expected a side-by-side pair (even frame width), found width {first.shape[1]}"
        )
    return Recording(
        str(p),
        (first.shape[1] // 2, first.shape[0]),
        n,
        lambda fps: frames_side_by_side(p, fps),
    )


def open_two_videos(left: str | Path, right: str | Path) -> Recording:
    """Synchronised left and right videos, checked (same image size; stops at the shorter)."""
    lp, rp = Path(left), Path(right)
    fl, nl = _probe_video(lp, "the left camera's video (--left)")
    fr, nr = _probe_video(rp, "the right camera's video (--right)")
    if fl.shape[:2] != fr.shape[:2]:
        raise SourceError(
            f"{rp}: expected {fl.shape[1]}x{fl.shape[0]} frames like {lp}, "
            f"found {fr.shape[1]}x{fr.shape[0]}"
        )
    n = None if nl is None or nr is None else min(nl, nr)
    return Recording(
        f"{lp} + {rp}", (fl.shape[1], fl.shape[0]), n, lambda fps: frames_two_videos(lp, rp, fps)
    )


def open_image_folder(folder: str | Path) -> Recording:
    """An image folder with ``left/`` and ``right/`` (paired by sorted name), checked."""
    d = Path(folder)
    if not d.is_dir():
        found = "a file" if d.exists() else "no such folder"
        raise SourceError(f"{d}: expected a folder with left/ and right/ images, found {found}")
    lefts, rights = d / "left", d / "right"
    for sub in (lefts, rights):
        if not sub.is_dir():
            raise SourceError(f"{sub}: expected a subfolder of images, found no such folder")
    lp, rp = _images(lefts), _images(rights)
    if len(lp) != len(rp) or not lp:
        raise SourceError(
            f"{d}: expected as many left as right images (>0), found {len(lp)} and {len(rp)}"
        )
    il, ir = _read_pair(lp[0], rp[0])
    if il.shape[:2] != ir.shape[:2]:
        raise SourceError(
            f"{rp[0]}: expected {il.shape[1]}x{il.shape[0]} like {lp[0]}, "
            f"found {ir.shape[1]}x{ir.shape[0]}"
        )
    _stamps(d)  # a malformed stamps.csv is refused here, not halfway through
    return Recording(
        str(d), (il.shape[1], il.shape[0]), len(lp), lambda fps: frames_image_folder(d, fps)
    )


def frames_side_by_side(path: str | Path, fps: float) -> Iterator[StereoFrame]:
    """Stereo frames split from a side-by-side video (left half, right half)."""
    p = Path(path)
    cap = _open_video(p)
    rate = cap.get(cv2.CAP_PROP_FPS) or fps
    i = 0
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            if img.shape[1] % 2:
                raise SourceError(f"{p}: expected an even frame width, found {img.shape[1]}")
            yield StereoFrame.from_side_by_side(np.asarray(img, np.uint8), i / rate, i)
            i += 1
    finally:
        cap.release()


def frames_two_videos(left: str | Path, right: str | Path, fps: float) -> Iterator[StereoFrame]:
    """Stereo frames from synchronised left and right videos (stops at the shorter)."""
    cl, cr = _open_video(Path(left)), _open_video(Path(right))
    rate = cl.get(cv2.CAP_PROP_FPS) or fps
    i = 0
    try:
        while True:
            okl, il = cl.read()
            okr, ir = cr.read()
            if not (okl and okr):
                break
            yield StereoFrame(i / rate, np.asarray(il, np.uint8), np.asarray(ir, np.uint8), i)
            i += 1
    finally:
        cl.release()
        cr.release()


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _read_pair(a: Path, b: Path) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    il, ir = cv2.imread(str(a), cv2.IMREAD_COLOR), cv2.imread(str(b), cv2.IMREAD_COLOR)
    if il is None or ir is None:
        raise SourceError(f"{a if il is None else b}: expected an image, found unreadable data")
    return np.asarray(il, np.uint8), np.asarray(ir, np.uint8)


def _stamps(folder: Path) -> dict[int, float]:
    """``stamps.csv`` (``index,stamp_s`` rows) of an image folder; empty when there is none."""
    sp = folder / "stamps.csv"
    stamps: dict[int, float] = {}
    if not sp.is_file():
        return stamps
    with sp.open(encoding="utf-8") as fh:
        for k, row in enumerate(csv.DictReader(fh)):
            try:
                stamps[int(row["index"])] = float(row["stamp_s"])
            except (KeyError, TypeError, ValueError):
                raise SourceError(
                    f"{sp}: row {k + 2}: expected columns index,stamp_s with numbers, "
                    f"found {dict(row)}"
                ) from None
    return stamps


def frames_image_folder(folder: str | Path, fps: float) -> Iterator[StereoFrame]:
    """Stereo frames from ``DIR/left`` and ``DIR/right`` (paired by sorted order)."""
    d = Path(folder)
    lefts, rights = d / "left", d / "right"
    if not lefts.is_dir() or not rights.is_dir():
        raise SourceError(f"{d}: expected subfolders left/ and right/, found none")
    lp, rp = _images(lefts), _images(rights)
    if len(lp) != len(rp) or not lp:
        raise SourceError(
            f"{d}: expected as many left as right images (>0), found {len(lp)} and {len(rp)}"
        )
    stamps = _stamps(d)
    for i, (a, b) in enumerate(zip(lp, rp, strict=True)):
        il, ir = _read_pair(a, b)
        yield StereoFrame(stamps.get(i, i / fps), il, ir, i)


OBS_FIELDS = (
    "frame", "stamp_s", "track_id", "x_m", "y_m", "z_m", "range_m",
    "cov_xx_m2", "cov_xy_m2", "cov_xz_m2", "cov_yy_m2", "cov_yz_m2", "cov_zz_m2",
    "body_length_m", "body_length_sigma_m", "gt_fish_id",
)  # fmt: skip


@dataclass
class RecordingWriter:
    """Writes the CSVs and the annotated video as frames come in, and the summary at the end."""

    out_dir: Path
    detector_name: str
    pipeline: str
    video: bool = True
    fps: float = 25.0
    _obs: TextIO | None = None
    _closest: TextIO | None = None
    _obs_csv: Any = None
    _closest_csv: Any = None
    _writer: cv2.VideoWriter | None = None
    min_range_m: list[float] = field(default_factory=list)
    frames: int = 0
    fish_rows: int = 0
    detect_s: float = 0.0
    rest_s: float = 0.0

    def __post_init__(self) -> None:
        # Exclusive creation ("x"): a writer never replaces an earlier run's files.
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._obs = (self.out_dir / "observations.csv").open("x", newline="", encoding="utf-8")
        self._obs_csv = csv.writer(self._obs)
        self._obs_csv.writerow(OBS_FIELDS)
        self._closest = (self.out_dir / "closest.csv").open("x", newline="", encoding="utf-8")
        self._closest_csv = csv.writer(self._closest)
        self._closest_csv.writerow(("frame", "stamp_s", "n_fish", "min_range_m"))

    def add(self, frame: StereoFrame, res: PerceptionResult) -> None:
        """Record one processed frame."""
        obs = res.observations
        ranges = np.linalg.norm(obs.position_m, axis=1)
        for k in range(len(obs)):
            c = obs.cov_m2[k]
            gt = -1 if obs.gt_fish_id is None else int(obs.gt_fish_id[k])
            p = obs.position_m[k]
            cov = (c[0, 0], c[0, 1], c[0, 2], c[1, 1], c[1, 2], c[2, 2])
            self._obs_csv.writerow(
                [frame.index, f"{obs.stamp_s:.6f}", int(obs.track_id[k]), *(f"{v:.5f}" for v in p),
                 f"{ranges[k]:.5f}", *(f"{v:.3e}" for v in cov),
                 f"{obs.body_length_m[k]:.4f}", f"{obs.body_length_sigma_m[k]:.4f}", gt]
            )  # fmt: skip
        m = float(ranges.min()) if len(ranges) else float("nan")
        self._closest_csv.writerow([frame.index, f"{frame.stamp_s:.6f}", len(obs), f"{m:.5f}"])
        if len(ranges):
            self.min_range_m.append(m)
        self.frames += 1
        self.fish_rows += len(obs)
        self.detect_s += res.detect_s
        self.rest_s += res.rest_s
        if self.video:
            img = annotate(frame.left, res)
            if self._writer is None:
                h, w = img.shape[:2]
                fourcc = cv2.VideoWriter.fourcc(*"mp4v")
                self._writer = cv2.VideoWriter(
                    str(self.out_dir / "annotated.mp4"), fourcc, self.fps, (w, h)
                )
            self._writer.write(img)

    def _close_files(self) -> None:
        for fh in (self._obs, self._closest):
            if fh is not None:
                fh.close()
        if self._writer is not None:
            self._writer.release()

    def abort(self) -> None:
        """Close the files without a summary (the caller discards the folder)."""
        self._close_files()

    def close(self) -> dict[str, Any]:
        """Flush the files and write ``summary.json``; returns the summary."""
        self._close_files()
        mins = np.asarray(self.min_range_m)
        summary = {
            "detector": self.detector_name,
            "pipeline": self.pipeline,
            "frames": self.frames,
            "frames_with_fish": len(mins),
            "fish_observations": self.fish_rows,
            "min_distance_mean_m": float(mins.mean()) if len(mins) else None,
            "min_distance_sd_m": float(mins.std(ddof=1)) if len(mins) > 1 else None,
            "detector_ms_per_frame": 1e3 * self.detect_s / max(self.frames, 1),
            "rest_ms_per_frame": 1e3 * self.rest_s / max(self.frames, 1),
        }
        with (self.out_dir / "summary.json").open("x", encoding="utf-8") as fh:
            fh.write(json.dumps(summary, indent=2))
        return summary


def annotate(image: NDArray[np.uint8], res: PerceptionResult) -> NDArray[np.uint8]:
    """The left image with each matched fin's box, track id and 3D position (m)."""
    out = np.asarray(
        image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), np.uint8
    )
    scale = max(out.shape[1] / 1920.0, 0.35)
    for b in res.left.xyxy_px:
        cv2.rectangle(
            out, (round(b[0]), round(b[1])), (round(b[2]), round(b[3])), (120, 120, 120), 1
        )
    obs = res.observations
    for k in range(len(obs)):
        b = res.left.xyxy_px[res.matches.left_index[k]]
        x, y, z = obs.position_m[k]
        cv2.rectangle(out, (round(b[0]), round(b[1])), (round(b[2]), round(b[3])), (0, 255, 255), 2)
        tid = int(obs.track_id[k])
        label = f"{'#' + str(tid) if tid >= 0 else 'new'} ({x:+.2f},{y:+.2f},{z:.2f}) m"
        cv2.putText(out, label, (round(b[0]), max(round(b[1]) - 4, 10)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5 * scale, (0, 255, 255), max(1, round(scale)), cv2.LINE_AA)  # fmt: skip
    return out

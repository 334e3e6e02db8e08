"""Camera sources of ``fishaware run`` and the live observation source (no sockets, no vehicle)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from bridge.frame_source import (
    ImageFolderSource,
    RawFrame,
    SourceError,
    gstreamer_available,
    natural_key,
    open_camera,
)
from bridge.live_source import GroundTruthReplay, LiveObservationSource, LiveSourceConfig
from fishaware.frames import Frame
from fishaware.types import FishObservations, StereoFrame
from perception.detector import GroundTruthDetector

W, H = 64, 48  # one camera's image


def _pair(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Left image at grey level 10 + 20 i, right image at 200 - 20 i (readable through a codec)."""
    left = np.full((H, W, 3), 10 + 20 * i, np.uint8)
    right = np.full((H, W, 3), 200 - 20 * i, np.uint8)
    return left, right


def _write_video(path: Path, frames: list[np.ndarray], fps: float) -> Path:
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (w, h))
    assert vw.isOpened(), "MJPG writer unavailable in this OpenCV build"
    for f in frames:
        vw.write(f)
    vw.release()
    return path


def _read_all(src, limit: int = 100) -> list[RawFrame]:
    out = []
    while len(out) < limit and (f := src.read()) is not None:
        out.append(f)
    return out


def test_side_by_side_video_is_split_and_stamped_at_its_fps(tmp_path):
    sbs = [np.concatenate(_pair(i), axis=1) for i in range(4)]
    video = _write_video(tmp_path / "stereo.avi", sbs, fps=12.5)
    src = open_camera(str(video), expected_size_px=(W, H))
    frames = _read_all(src)
    src.close()
    means = [(float(f.left.mean()), float(f.right.mean())) for f in frames]
    print("side-by-side: fps", src.fps, "means", [(round(a), round(b)) for a, b in means])
    assert src.paced and src.fps == pytest.approx(12.5)
    assert len(frames) == 4
    assert all(f.left.shape == (H, W, 3) and f.right.shape == (H, W, 3) for f in frames)
    for i, (f, (ml, mr)) in enumerate(zip(frames, means, strict=True)):
        assert f.index == i
        assert f.source_stamp_s == pytest.approx(i / 12.5)
        assert ml == pytest.approx(10 + 20 * i, abs=4)  # left half stays left
        assert mr == pytest.approx(200 - 20 * i, abs=4)


def test_two_videos_pair_left_and_right_and_loop(tmp_path):
    lv = _write_video(tmp_path / "l.avi", [_pair(i)[0] for i in range(3)], fps=10.0)
    rv = _write_video(tmp_path / "r.avi", [_pair(i)[1] for i in range(3)], fps=10.0)
    src = open_camera(str(lv), str(rv), loop=True, expected_size_px=(W, H))
    frames = _read_all(src, limit=7)
    src.close()
    idx = [f.index for f in frames]
    print("two videos, looped: indices", idx)
    assert idx == [0, 1, 2, 0, 1, 2, 0]
    assert frames[3].right.mean() == pytest.approx(200, abs=4)
    assert frames[2].left.mean() == pytest.approx(50, abs=4)


def test_image_folder_natural_order_and_stamps(tmp_path):
    d = tmp_path / "rec"
    (d / "left").mkdir(parents=True)
    (d / "right").mkdir()
    order = [1, 2, 10]  # plain sorting would give f1, f10, f2
    for k, i in enumerate(order):
        left, right = _pair(k)
        cv2.imwrite(str(d / "left" / f"f{i}.png"), left)
        cv2.imwrite(str(d / "right" / f"f{i}.png"), right)
    (d / "stamps.csv").write_text("index,stamp_s\n0,0.0\n1,0.25\n2,0.5\n")
    src = open_camera(str(d), expected_size_px=(W, H))
    assert isinstance(src, ImageFolderSource)
    frames = _read_all(src)
    levels = [int(f.left[0, 0, 0]) for f in frames]
    print("image folder: levels", levels, "stamps", [f.source_stamp_s for f in frames], src.fps)
    assert levels == [10, 30, 50]  # PNG is lossless: exact
    assert [f.source_stamp_s for f in frames] == [0.0, 0.25, 0.5]
    assert src.fps == pytest.approx(4.0)
    assert sorted(["f10", "f2", "f1"], key=natural_key) == ["f1", "f2", "f10"]


def test_flat_folder_of_side_by_side_images(tmp_path):
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.concatenate(_pair(i), axis=1))
    frames = _read_all(ImageFolderSource(tmp_path, fps=5.0, expected_size_px=(W, H)))
    assert [int(f.right[0, 0, 0]) for f in frames] == [200, 180]
    assert [f.source_stamp_s for f in frames] == [0.0, 0.2]


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda d: str(d / "missing.avi"), "found no such file or folder"),
        (lambda d: str(d), "found no images"),
        (lambda d: "/dev/video97", "found none that opens"),
        (lambda d: "videotestsrc ! appsink", "GStreamer"),
    ],
    ids=["missing", "empty-folder", "no-device", "gstreamer"],
)
def test_bad_sources_name_themselves(tmp_path, make, needle):
    source = make(tmp_path)
    if needle == "GStreamer" and gstreamer_available():
        needle = "found none that opens"  # this build has GStreamer; the pipeline still fails
    with pytest.raises(SourceError) as err:
        open_camera(source)
    print(f"{source!r}: {err.value}")
    assert source in str(err.value) and needle in str(err.value)


def test_gstreamer_flag_matches_build_information():
    info = cv2.getBuildInformation()
    line = next(ln for ln in info.splitlines() if "GStreamer:" in ln)
    assert gstreamer_available() == ("YES" in line.upper())


def test_size_and_layout_errors(tmp_path):
    odd = tmp_path / "odd"
    odd.mkdir()
    cv2.imwrite(str(odd / "0.png"), np.zeros((H, 2 * W + 1, 3), np.uint8))
    with pytest.raises(SourceError, match="even width"):
        ImageFolderSource(odd).read()
    sbs = [np.concatenate(_pair(0), axis=1)]
    video = _write_video(tmp_path / "v.avi", sbs, fps=10.0)
    with pytest.raises(SourceError, match=r"expected 1920x1200 .* found 64x48"):
        open_camera(str(video), expected_size_px=(1920, 1200)).read()
    lopsided = tmp_path / "lop"
    (lopsided / "left").mkdir(parents=True)
    (lopsided / "right").mkdir()
    cv2.imwrite(str(lopsided / "left" / "0.png"), _pair(0)[0])
    with pytest.raises(SourceError, match="found 1 and 0"):
        open_camera(str(lopsided))


# ------------------------------------------------------------------ live observation source
class _MemoryCamera:
    """A paced in-memory recording of ``n`` frames at ``fps``."""

    def __init__(self, n: int, fps: float) -> None:
        self.name, self.paced, self.fps = "memory", True, fps
        self._n, self._i = n, 0
        self.closed = False

    def read(self) -> RawFrame | None:
        if self._i >= self._n:
            return None
        i = self._i
        self._i += 1
        img = np.full((8, 8), i, np.uint8)
        return RawFrame(img, img, i, i / self.fps)

    def close(self) -> None:
        self.closed = True


@dataclass
class _Result:
    observations: FishObservations


class _SlowPerception:
    """Stands in for ``Perception``: takes ``delay_s`` per frame, records what it saw."""

    def __init__(self, delay_s: float) -> None:
        self.delay_s = delay_s
        self.seen: list[tuple[int, float]] = []

    def step(self, frame: StereoFrame) -> _Result:
        time.sleep(self.delay_s)
        self.seen.append((int(frame.left[0, 0]), frame.stamp_s))
        return _Result(FishObservations.empty(frame.stamp_s))


def _drain(src: LiveObservationSource, timeout_s: float = 10.0) -> list[FishObservations]:
    out: list[FishObservations] = []
    deadline = time.monotonic() + timeout_s
    while not src.ended.is_set() and time.monotonic() < deadline:
        out += src.poll(time.monotonic())
        time.sleep(0.01)
    time.sleep(0.3)
    return out + src.poll(time.monotonic())


def test_recording_is_paced_and_stamped_at_capture():
    cam = _MemoryCamera(10, fps=20.0)
    perception = _SlowPerception(0.0)
    t0 = time.monotonic()
    src = LiveObservationSource(cam, perception, time.monotonic).start()  # type: ignore[arg-type]
    obs = _drain(src)
    elapsed = time.monotonic() - t0
    src.close()
    stamps = np.array([o.stamp_s for o in obs])
    gaps = np.diff(stamps)
    print(f"10 frames at 20 fps took {elapsed:.3f} s; stamp gaps {np.round(gaps, 3).tolist()}")
    print("stats", src.stats.summary())
    assert cam.closed
    assert src.stats.captured == 10
    assert len(obs) == src.stats.perceived >= 8
    assert elapsed >= 0.45 - 0.02  # 9 periods of 50 ms: paced, not as fast as possible
    assert np.all(gaps > 0)
    assert stamps[-1] - stamps[0] >= 0.05 * (len(obs) - 1) - 0.02  # capture times, not read-ahead


def test_slow_perception_drops_frames_newest_wins_and_stale():
    cam = _MemoryCamera(30, fps=50.0)
    perception = _SlowPerception(0.06)  # 3 camera periods per frame
    cfg = LiveSourceConfig(max_frame_age_s=0.015)
    src = LiveObservationSource(cam, perception, time.monotonic, cfg).start()  # type: ignore[arg-type]
    obs = _drain(src)
    src.close()
    s = src.stats
    seen = [i for i, _ in perception.seen]
    print("seen frames", seen, "stats", s.summary())
    assert s.captured == 30
    assert s.overwritten > 0 and s.stale > 0
    assert s.perceived == len(seen) == len(obs) < 30
    # every captured frame is accounted for: replaced, too old, perceived, or last in the slot
    assert s.captured - (s.overwritten + s.stale + s.perceived) in (0, 1)
    assert seen == sorted(seen)  # never an older frame after a newer one
    assert np.all(np.diff(seen) >= 2)  # while perceiving, newer frames replaced waiting ones


def test_perception_error_is_reported_not_swallowed():
    class Broken:
        def step(self, frame: StereoFrame) -> _Result:
            raise ValueError("frame 0: the right image is missing")

    src = LiveObservationSource(_MemoryCamera(5, 50.0), Broken(), time.monotonic).start()  # type: ignore[arg-type]
    assert not src.wait_first(2.0)
    src.close()
    print("failed:", src.failed)
    assert src.failed is not None and "right image is missing" in src.failed


def test_ground_truth_replay_serves_recording_boxes_at_live_stamps():
    rec = {
        "index": 3,
        "stamp_s": 0.6,
        "left": {"fish_id": [7], "xyxy_px": [[10.0, 12.0, 20.0, 18.0]]},
        "right": {"fish_id": [7], "xyxy_px": [[4.0, 12.0, 14.0, 18.0]]},
    }
    gt = GroundTruthReplay(GroundTruthDetector([rec]))
    img = np.zeros((48, 64, 3), np.uint8)
    live = StereoFrame(1234.5, img, img, 99)
    gt.bind(live, RawFrame(img, img, 3, 0.6))
    left = gt.detect(img, 1234.5, Frame.CAM_LEFT_OPTICAL)
    right = gt.detect(img, 1234.5, Frame.CAM_RIGHT_OPTICAL)
    other = gt.detect(img, 1235.0, Frame.CAM_LEFT_OPTICAL)
    print("replayed", left.xyxy_px.tolist(), right.xyxy_px.tolist(), "unbound", len(other))
    assert left.stamp_s == 1234.5 and left.xyxy_px.tolist() == [[10.0, 12.0, 20.0, 18.0]]
    assert right.gt_fish_id is not None and right.gt_fish_id.tolist() == [7]
    assert len(other) == 0
    with pytest.raises(ValueError, match="found a live device"):
        gt.bind(live, RawFrame(img, img, 0, None))


def test_close_stops_threads_promptly():
    src = LiveObservationSource(
        _MemoryCamera(10_000, fps=5.0),
        _SlowPerception(0.0),  # type: ignore[arg-type]
        time.monotonic,
    ).start()
    time.sleep(0.3)
    t0 = time.monotonic()
    src.close()
    alive = [t.name for t in threading.enumerate() if t.name in ("camera", "perception")]
    print(f"close took {time.monotonic() - t0:.3f} s; threads left {alive}")
    assert not alive

"""The live ``ObservationSource``: a camera read and perceived on threads, newest frame wins.

Two threads keep the image path in this process and off the control loop:

- the *capture* thread reads the camera as fast as it delivers (a recording: at its own frame
  rate, so the loop sees real time), stamps each pair on the runtime's clock the moment it is
  read, and puts it in a one-slot buffer; a pair still waiting when the next one arrives is
  replaced (counted in ``stats.overwritten``), never queued;
- the *perception* thread takes the newest pair, drops it if it is already older than
  ``max_frame_age_s`` (``stats.stale``), runs ``perception.runner.Perception`` on it and keeps
  the ``FishObservations`` for the runtime's next ``poll()``.

So perception that is slower than the camera costs frames, not latency. A recording that ends
sets ``ended``; a device that delivers nothing for ``camera_lost_s``, or a perception stage that
raises, sets ``error`` (the run then stops the vehicle and says why).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bridge.frame_source import FrameSource, RawFrame
from fishaware.config import spec
from fishaware.frames import Frame
from fishaware.types import Detections, FishObservations, StereoFrame
from perception.detector import GroundTruthDetector
from perception.runner import Perception


@dataclass(frozen=True, slots=True)
class LiveSourceConfig:
    """How the live camera source treats late frames and a silent camera."""

    max_frame_age_s: float = spec(
        0.5, 0.01, 10.0, "a frame older than this when perception is free is dropped, s"
    )
    camera_lost_s: float = spec(
        3.0, 0.1, 60.0, "a device that delivers no frame for this long has failed, s"
    )
    max_pending_frames: int = spec(
        64, 1, 10000, "observation frames kept between polls (oldest dropped beyond), frames"
    )


@dataclass
class LiveSourceStats:
    """Counters of the live source (printed at the end of a run and stored in run.json)."""

    captured: int = 0
    overwritten: int = 0
    stale: int = 0
    perceived: int = 0
    polled: int = 0
    perceive_s_total: float = 0.0
    capture_to_observation_s: deque[float] = dataclasses.field(
        default_factory=lambda: deque(maxlen=100_000)
    )

    def summary(self) -> dict[str, float | int | None]:
        """Counts plus median/p95 time from capture to observations ready, ms."""
        lat = np.asarray(self.capture_to_observation_s) * 1e3
        return {
            "captured": self.captured,
            "overwritten": self.overwritten,
            "stale": self.stale,
            "perceived": self.perceived,
            "polled": self.polled,
            "perception_ms_mean": (
                1e3 * self.perceive_s_total / self.perceived if self.perceived else None
            ),
            "capture_to_observation_ms_median": float(np.median(lat)) if len(lat) else None,
            "capture_to_observation_ms_p95": float(np.percentile(lat, 95)) if len(lat) else None,
        }


class GroundTruthReplay:
    """A rendered recording's ground-truth boxes, served for frames stamped on the live clock.

    ``perception.detector.GroundTruthDetector`` looks its boxes up by the recording's own stamp;
    live frames carry the capture time. ``bind(frame, raw)`` (called by the live source before
    perception) remembers which recording stamp each live stamp stands for.
    """

    def __init__(self, inner: GroundTruthDetector) -> None:
        self.inner = inner
        self.name = f"{inner.name} [testing only]"
        self._recording_stamp: dict[float, float] = {}

    def bind(self, frame: StereoFrame, raw: RawFrame) -> None:
        """The live ``frame`` is the recording's frame ``raw``."""
        if raw.source_stamp_s is None:
            raise ValueError(
                "ground-truth detector: expected a recording (file or image folder) as the "
                "camera, found a live device or pipeline"
            )
        self._recording_stamp = {frame.stamp_s: raw.source_stamp_s}

    def detect(self, image: np.ndarray, stamp_s: float, camera: Frame) -> Detections:
        """The recording's boxes for the bound frame, restamped to ``stamp_s``."""
        rec_stamp = self._recording_stamp.get(stamp_s)
        if rec_stamp is None:
            return Detections.empty(stamp_s, camera)
        dets = self.inner.detect(image, rec_stamp, camera)
        return dataclasses.replace(dets, stamp_s=stamp_s)


class LiveObservationSource:
    """``ObservationSource`` over a camera and the image pipeline (see the module docstring).

    Args:
        camera: where the stereo pairs come from.
        perception: detector -> ByteTrack -> stereo depth.
        clock: the runtime's clock (monotonic live), s; frames are stamped with it.
        cfg: late-frame and camera-loss settings.
        on_frame: called on the perception thread with each frame before it is perceived
            (``GroundTruthReplay.bind`` uses it).
    """

    def __init__(
        self,
        camera: FrameSource,
        perception: Perception,
        clock: Callable[[], float] = time.monotonic,
        cfg: LiveSourceConfig | None = None,
        on_frame: Callable[[StereoFrame, RawFrame], None] | None = None,
    ) -> None:
        self.camera = camera
        self.perception = perception
        self.clock = clock
        self.cfg = cfg or LiveSourceConfig()
        self.on_frame = on_frame
        self.stats = LiveSourceStats()
        self.ended = threading.Event()
        self.error: BaseException | None = None
        self._slot: tuple[StereoFrame, RawFrame] | None = None
        self._cv = threading.Condition()
        self._out: deque[FishObservations] = deque(maxlen=self.cfg.max_pending_frames)
        self._out_lock = threading.Lock()
        self._first = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._seq = 0

    # ------------------------------------------------------------------------ lifecycle
    def start(self) -> LiveObservationSource:
        """Start the capture and perception threads."""
        for target, name in ((self._capture, "camera"), (self._perceive, "perception")):
            t = threading.Thread(target=self._guard(target), name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def close(self) -> None:
        """Stop both threads and release the camera."""
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads.clear()
        self.camera.close()

    def wait_first(self, timeout_s: float) -> bool:
        """Wait until the first frame has been perceived (or the source ended or failed)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._first.wait(0.05):
                return True
            if self.error is not None or self.ended.is_set():
                return False
        return False

    @property
    def failed(self) -> str | None:
        """Why the source can no longer deliver, or None while it can."""
        if self.error is not None:
            return f"{type(self.error).__name__}: {self.error}"
        if self.ended.is_set():
            return f"camera {self.camera.name}: the recording ended"
        return None

    # --------------------------------------------------------------------------- polling
    def poll(self, now_s: float) -> list[FishObservations]:
        """Every frame perceived since the last call, oldest first."""
        with self._out_lock:
            out = list(self._out)
            self._out.clear()
        self.stats.polled += len(out)
        return out

    # --------------------------------------------------------------------------- threads
    def _guard(self, target: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                target()
            except BaseException as exc:  # reported through ``failed``; the run stops on it
                self.error = exc
                with self._cv:
                    self._cv.notify_all()

        return run

    def _capture(self) -> None:
        cam = self.camera
        t0: float | None = None  # clock time the recording's stamp s0 is played at
        s0 = prev = 0.0
        last_frame = self.clock()
        while not self._stop.is_set():
            raw = cam.read()
            now = self.clock()
            if raw is None:
                if cam.paced:
                    self.ended.set()
                    return
                if now - last_frame > self.cfg.camera_lost_s:
                    raise RuntimeError(
                        f"camera {cam.name}: expected frames, found none for "
                        f"{now - last_frame:.1f} s"
                    )
                self._stop.wait(0.01)
                continue
            if cam.paced and raw.source_stamp_s is not None:
                # a recording plays at its own rate: frame i is due at t0 + (stamp_i - s0)
                stamp = raw.source_stamp_s
                if t0 is None:
                    t0, s0 = now, stamp
                elif stamp <= prev:  # looped: the first frame follows the last one a period on
                    t0, s0 = t0 + (prev - s0) + 1.0 / cam.fps, stamp
                prev = stamp
                due = t0 + (stamp - s0)
                if due > now:
                    self._stop.wait(due - now)
                    now = self.clock()
            last_frame = now
            frame = StereoFrame(now, raw.left, raw.right, self._seq)
            self._seq += 1
            with self._cv:
                self.stats.captured += 1
                if self._slot is not None:
                    self.stats.overwritten += 1
                self._slot = (frame, raw)
                self._cv.notify_all()

    def _perceive(self) -> None:
        while not self._stop.is_set():
            with self._cv:
                while self._slot is None and not self._stop.is_set():
                    if self.ended.is_set() or self.error is not None:
                        return
                    self._cv.wait(0.05)
                if self._stop.is_set() or self._slot is None:
                    return
                frame, raw = self._slot
                self._slot = None
            if self.clock() - frame.stamp_s > self.cfg.max_frame_age_s:
                self.stats.stale += 1
                continue
            if self.on_frame is not None:
                self.on_frame(frame, raw)
            t0 = time.perf_counter()
            result = self.perception.step(frame)
            self.stats.perceive_s_total += time.perf_counter() - t0
            self.stats.perceived += 1
            self.stats.capture_to_observation_s.append(self.clock() - frame.stamp_s)
            with self._out_lock:
                self._out.append(result.observations)
            self._first.set()

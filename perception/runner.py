"""The perception stage as one object: detector -> ByteTrack -> stereo depth, per stereo frame.

``Perception.step(frame)`` runs the detector on the left image (and on the right one unless
the right boxes come from the row search), tracks the left boxes, and turns the stereo pairs
into ``FishObservations`` with SegmentDepth or BBoxDepth. Timings of each part are kept for
the offline tool's report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from fishaware.config import spec
from fishaware.frames import Frame
from fishaware.types import Detections, FishObservations, StereoFrame
from perception.bytetrack import ByteTrackConfig, ByteTracker
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth
from perception.detector import Detector
from perception.onnx_detector import DetectorConfig
from perception.stereo import StereoMatches


@dataclass(frozen=True, slots=True)
class PerceptionConfig:
    """The ``perception`` section of the config file."""

    source: str = spec(
        "observation_model",
        doc="closed loop: 'observation_model' (boxes from the simulator, fast) or 'images'",
    )
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    tracker: ByteTrackConfig = field(default_factory=ByteTrackConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)

    def __post_init__(self) -> None:
        if self.source not in ("observation_model", "images"):
            raise ValueError(
                f"source: expected 'observation_model' or 'images', found {self.source!r}"
            )


@dataclass(frozen=True, slots=True)
class PerceptionResult:
    """Everything one frame produced (observations plus what led to them)."""

    observations: FishObservations
    left: Detections
    right: Detections | None
    matches: StereoMatches
    detect_s: float
    rest_s: float


class Perception:
    """Detector, 2D tracker and stereo depth around one calibration."""

    def __init__(self, calib: StereoCalibration, detector: Detector, cfg: PerceptionConfig) -> None:
        self.calib = calib
        self.detector = detector
        self.cfg = cfg
        self.tracker = ByteTracker(cfg.tracker)
        self.depth = StereoDepth(calib, cfg.depth)

    def step(self, frame: StereoFrame) -> PerceptionResult:
        """Process one stereo frame (``frame.stamp_s`` is the time everything is stamped with)."""
        if frame.right is None:
            raise ValueError(f"frame {frame.index}: the right image is missing")
        t0 = time.perf_counter()
        left = self.detector.detect(frame.left, frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
        right = None
        if self.cfg.depth.right_source == "detector":
            right = self.detector.detect(frame.right, frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
        t1 = time.perf_counter()
        left = self.tracker.step(left)
        obs, matches = self.depth.process(frame.left, frame.right, left, right)
        t2 = time.perf_counter()
        return PerceptionResult(obs, left, right, matches, t1 - t0, t2 - t1)

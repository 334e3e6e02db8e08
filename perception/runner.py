"""The perception stage as one object: detector -> ByteTrack -> depth route, per stereo frame.

``Perception.step(frame)`` runs the detector on the left image (and on the right one unless
the right boxes come from the row search or the route does not use them), tracks the left
boxes, and turns them into ``FishObservations`` with the route ``PerceptionConfig.route``
names (built through ``perception.routes``): SegmentDepth (default), BBoxDepth, the
feature-matching route, or the monocular route with its online scale fit to a stereo route's
depths (which carries on alone on frames without a right image). With ``segmenter: sam`` the
left masks come from the SAM-class segmenter of the ``perception_routes`` section. Timings of
each part are kept for the offline tool's report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from fishaware.config import ConfigError, spec
from fishaware.frames import Frame
from fishaware.types import Detections, FishObservations, StereoFrame
from perception.bytetrack import ByteTrackConfig, ByteTracker
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth
from perception.detector import Detector
from perception.monodepth import MonoStats
from perception.onnx_detector import DetectorConfig
from perception.routes import RoutesConfig, make_mono_route, make_segmenter, make_stereo_route
from perception.sam import SamSegmenter
from perception.stereo import StereoMatches

RouteName = Literal["segment_depth", "bbox_depth", "feature", "monocular"]
ROUTES = ("segment_depth", "bbox_depth", "feature", "monocular")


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
    route: RouteName = spec(
        "segment_depth",
        doc="depth route: segment_depth | bbox_depth | feature | monocular "
        "(docs/perception_routes.md)",
    )
    mono_fit_from: Literal["segment_depth", "bbox_depth", "feature"] = spec(
        "segment_depth", doc="monocular route: the stereo route whose depths its scale fit uses"
    )
    segmenter: Literal["classical", "sam"] = spec(
        "classical", doc="fin masks: in-box segmentation, or SAM-class (perception_routes.sam)"
    )

    def __post_init__(self) -> None:
        if self.source not in ("observation_model", "images"):
            raise ValueError(
                f"source: expected 'observation_model' or 'images', found {self.source!r}"
            )
        if self.route not in ROUTES:
            raise ValueError(f"route: expected one of {', '.join(ROUTES)}, found {self.route!r}")


def check_route_models(cfg: PerceptionConfig, routes: RoutesConfig, source: str = "config") -> None:
    """Raise ``ConfigError`` when the selected route or segmenter needs a model file not named.

    Args:
        cfg: the ``perception`` section.
        routes: the ``perception_routes`` section.
        source: where the settings came from (a file name), for the message.
    """
    if cfg.route == "monocular" and not routes.mono.model_path:
        raise ConfigError(
            source,
            "perception_routes.mono.model_path",
            "a monocular depth ONNX file (needed by perception.route: monocular)",
            routes.mono.model_path,
        )
    if cfg.segmenter == "sam":
        for key in ("encoder_path", "decoder_path"):
            if not getattr(routes.sam, key):
                raise ConfigError(
                    source,
                    f"perception_routes.sam.{key}",
                    "a SAM-class ONNX file (needed by perception.segmenter: sam)",
                    getattr(routes.sam, key),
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
    mono: MonoStats | None = None


def _mono_matches(left_index: np.ndarray) -> StereoMatches:
    """Matches of monocular observations: row k came from left detection ``left_index[k]``."""
    n = len(left_index)
    return StereoMatches(
        np.asarray(left_index, np.int64),
        np.full(n, -1, np.int64),
        np.full(n, np.nan),
        np.full((n, 4), np.nan),
    )


class Perception:
    """Detector, 2D tracker and the selected depth route around one calibration.

    Args:
        calib: the stereo calibration.
        detector: the fin detector (run on both images when the route uses right boxes).
        cfg: the ``perception`` section (``route``, ``segmenter``, ``mono_fit_from``).
        routes: the ``perception_routes`` section (matcher, monocular and SAM-class models);
            defaults when None.
        source: where the settings came from, for ``ConfigError`` messages.

    Raises:
        ConfigError: the route or segmenter needs a model file the config does not name.
    """

    def __init__(
        self,
        calib: StereoCalibration,
        detector: Detector,
        cfg: PerceptionConfig,
        routes: RoutesConfig | None = None,
        source: str = "config",
    ) -> None:
        self.calib = calib
        self.detector = detector
        self.cfg = cfg
        self.routes = routes if routes is not None else RoutesConfig()
        check_route_models(cfg, self.routes, source)
        self.tracker = ByteTracker(cfg.tracker)
        stereo_name: str = cfg.mono_fit_from if cfg.route == "monocular" else cfg.route
        if stereo_name == "segment_depth" and cfg.depth.pipeline == "bbox_depth":
            stereo_name = "bbox_depth"  # the older key depth.pipeline still selects BBoxDepth
        # SegmentDepth/BBoxDepth keep the perception section's depth settings.
        self.depth: Any = (
            StereoDepth(calib, replace(cfg.depth, pipeline=stereo_name))  # type: ignore[arg-type]
            if stereo_name in ("segment_depth", "bbox_depth")
            else make_stereo_route(stereo_name, calib, self.routes)
        )
        self.mono = make_mono_route(calib, self.routes) if cfg.route == "monocular" else None
        self.segmenter: SamSegmenter | None = (
            make_segmenter(self.routes) if cfg.segmenter == "sam" else None
        )
        self._uses_right_boxes = stereo_name != "feature" and cfg.depth.right_source == "detector"

    def step(self, frame: StereoFrame) -> PerceptionResult:
        """Process one stereo frame (``frame.stamp_s`` is the time everything is stamped with).

        Raises:
            ValueError: the right image is missing and the route is not ``monocular``.
        """
        if frame.right is None and self.mono is None:
            raise ValueError(f"frame {frame.index}: the right image is missing")
        t0 = time.perf_counter()
        left = self.detector.detect(frame.left, frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
        right = None
        if frame.right is not None and self._uses_right_boxes:
            right = self.detector.detect(frame.right, frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
        t1 = time.perf_counter()
        left = self.tracker.step(left)
        if self.segmenter is not None and len(left):
            left = replace(
                left, masks=self.segmenter.segment(frame.left, left, frame.stamp_s).masks
            )
        stereo = None
        matches: StereoMatches = _mono_matches(np.zeros(0, np.int64))
        if frame.right is not None:
            stereo, matches = self.depth.process(frame.left, frame.right, left, right)
        if self.mono is None:
            assert stereo is not None  # the right image is present (checked above)
            return PerceptionResult(stereo, left, right, matches, t1 - t0, time.perf_counter() - t1)
        obs, mono = self.mono.process(frame.left, left, stereo, frame.stamp_s)
        t2 = time.perf_counter()
        return PerceptionResult(
            obs, left, right, _mono_matches(mono.left_index), t1 - t0, t2 - t1, mono
        )

    def close(self) -> None:
        """Stop the SAM-class encoder thread, if any."""
        if self.segmenter is not None:
            self.segmenter.close()

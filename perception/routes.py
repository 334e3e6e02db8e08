"""Settings of the feature, monocular and SAM-class routes, and building them by name.

The ``perception_routes`` section of the config file maps onto ``RoutesConfig``.
``make_stereo_route`` returns an object with the same
``process(left_image, right_image, left, right)`` call as ``perception.depth.StereoDepth`` for
every stereo pipeline name (``segment_depth``, ``bbox_depth``, ``feature``), so a pipeline
runner can pick any of them by name; the monocular route needs the frame's stereo observations
and a stamp, and is built with ``make_mono_route``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from perception.calibration import StereoCalibration
from perception.features import FeatureConfig, FeatureDepth
from perception.monodepth import MonoDepth, MonoDepthConfig
from perception.sam import SamConfig, SamSegmenter

STEREO_ROUTES = ("segment_depth", "bbox_depth", "feature")


@dataclass(frozen=True, slots=True)
class RoutesConfig:
    """The ``perception_routes`` section: the feature, monocular and SAM-class routes."""

    feature: FeatureConfig = field(default_factory=FeatureConfig)
    mono: MonoDepthConfig = field(default_factory=MonoDepthConfig)
    sam: SamConfig = field(default_factory=SamConfig)


def make_stereo_route(name: str, calib: StereoCalibration, cfg: RoutesConfig) -> Any:
    """The stereo route ``name`` (``process(left_image, right_image, left, right)``)."""
    if name == "feature":
        return FeatureDepth(calib, cfg.feature)
    if name in ("segment_depth", "bbox_depth"):
        from perception.depth import DepthConfig, StereoDepth

        return StereoDepth(calib, DepthConfig(pipeline=name))  # type: ignore[arg-type]
    raise ValueError(f"pipeline: expected one of {', '.join(STEREO_ROUTES)}, found {name!r}")


def make_mono_route(calib: StereoCalibration, cfg: RoutesConfig) -> MonoDepth:
    """The monocular route (``cfg.mono.model_path`` must name the model)."""
    return MonoDepth(calib, cfg.mono)


def make_segmenter(cfg: RoutesConfig) -> SamSegmenter:
    """A SAM-class segmenter for one camera (``cfg.sam`` names the encoder and decoder)."""
    return SamSegmenter.from_config(cfg.sam)

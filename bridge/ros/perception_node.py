"""The ``perception`` node: the runtime's perception stage on stereo pairs, in this process.

The node runs ``perception.runner.Perception``, the same object ``fishaware run`` builds from
the config's ``perception`` (``route``: segment_depth | bbox_depth | feature | monocular,
``segmenter``) and ``perception_routes`` sections: detector on both images, ByteTrack, the
selected depth route. Only the observation cloud leaves the process. Its stereo pairs come

- from the image topics (``source`` parameter empty, the default): left and right ``Image``
  paired by stamp (``bridge.ros.sync``), each full frame deserialised from DDS; or
- straight from a recording (``source``: a video file, a side-by-side video, an image folder;
  ``source_right`` for a video pair), read with ``bridge.frame_source.open_camera`` and
  perceived on threads by ``bridge.live_source.LiveObservationSource`` as ``fishaware run``
  does: paced at the recording's rate, stamped on the node's clock when read, newest frame
  wins. No image crosses DDS.
"""

from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Image, PointCloud2

from bridge.frame_source import open_camera
from bridge.live_source import LiveObservationSource
from bridge.ros import common, convert
from bridge.ros.messages import fill_message
from bridge.ros.params import ConfigParameters
from bridge.ros.sync import StereoSync, SyncConfig
from fishaware.types import FishObservations, StereoFrame
from perception.calibration import StereoCalibration
from perception.detector import Detector
from perception.routes import RoutesConfig
from perception.runner import Perception, PerceptionConfig

#: How often the node collects the observations a directly read source perceived, s.
SOURCE_POLL_S = 0.02


class PerceptionNode(Node):
    """Stereo pairs (image topics or a recording read directly) to fish observations.

    Args:
        detector: finds fins in one image (``perception.detector.Detector``).
        calib: the stereo calibration.
        cfg: the config's ``perception`` section (route, segmenter, tracker, depth), declared
            read-only as ``perception.*`` parameters.
        routes: the ``perception_routes`` section (matcher, monocular, SAM-class models).
        sync_cfg: how images from the topics are paired.
        source: the ``source`` parameter's default: a recording to read directly ('' = the
            image topics).
        source_right: ``source_right``: the right camera's video for a video pair.
        source_fps: ``source_fps``: the recording's frame rate when it does not state one, Hz.
        source_loop: ``source_loop``: restart the recording at its end.
        config_source: where ``cfg``/``routes`` came from, for error messages.

    Raises:
        ConfigError: the route or segmenter needs a model file the config does not name.
        SourceError: ``source`` cannot be opened (naming it).
    """

    def __init__(
        self,
        detector: Detector,
        calib: StereoCalibration,
        cfg: PerceptionConfig | None = None,
        routes: RoutesConfig | None = None,
        sync_cfg: SyncConfig | None = None,
        name: str = "perception",
        source: str = "",
        source_right: str = "",
        source_fps: float = 25.0,
        source_loop: bool = False,
        config_source: str = "config",
    ) -> None:
        super().__init__(name)
        self.params = ConfigParameters(
            self, PerceptionConfig, cfg or PerceptionConfig(), section="perception",
            prefix="perception.",
        )  # fmt: skip
        self.perception = Perception(
            calib, detector, self.params.value, routes, source=config_source
        )
        self.source = str(self._read_only("source", source, "recording read directly ('': topics)"))
        right = str(self._read_only("source_right", source_right, "right video of a video pair"))
        fps = float(
            self._read_only("source_fps", float(source_fps), "recording rate if unstated, Hz")
        )
        loop = bool(self._read_only("source_loop", bool(source_loop), "restart at the end"))
        self._pub = self.create_publisher(PointCloud2, common.OBSERVATIONS, common.STATE_QOS)
        self.health = common.Health(self, name)
        self.mono_frames = 0
        self.live: LiveObservationSource | None = None
        if self.source:
            camera = open_camera(
                self.source, right or None, fps, loop,
                (calib.image_width_px, calib.image_height_px),
            )  # fmt: skip
            self.live = LiveObservationSource(camera, self.perception, self._now).start()
            self._work_s, self._perceived = 0.0, 0
            self.create_timer(SOURCE_POLL_S, self._poll_source)
            return
        self.sync_params = ConfigParameters(
            self,
            SyncConfig,
            sync_cfg or SyncConfig(),
            runtime=["max_wait_s"],
            section="sync",
            prefix="sync.",
        )
        self.sync = StereoSync(self.sync_params.value)
        self.sync_params.on_change(self._sync_changed)
        self.create_subscription(Image, common.LEFT_IMAGE, self._on_left, common.IMAGE_QOS)
        self.create_subscription(Image, common.RIGHT_IMAGE, self._on_right, common.IMAGE_QOS)

    def _read_only(self, name: str, default: Any, doc: str) -> Any:
        desc = ParameterDescriptor(description=doc, read_only=True)
        return self.declare_parameter(name, default, desc).value

    def _now(self) -> float:
        return common.now_s(self)

    def destroy_node(self) -> None:
        """Stop the source's threads (if any) and the perception stage, then the node."""
        if self.live is not None:
            self.live.close()
        self.perception.close()
        super().destroy_node()  # type: ignore[no-untyped-call]

    # ------------------------------------------------------------------ a recording, directly
    def _poll_source(self) -> None:
        live = self.live
        assert live is not None  # the timer exists only with a source
        for obs in live.poll(self._now()):
            self._publish(obs)
        st = live.stats
        if st.perceived > self._perceived:
            work_s = (st.perceive_s_total - self._work_s) / (st.perceived - self._perceived)
            self._work_s, self._perceived = st.perceive_s_total, st.perceived
            self.health.stats.record(work_s)
        self.health.extra = {
            "source": self.source,
            "captured": str(st.captured),
            "overwritten": str(st.overwritten),
            "stale": str(st.stale),
            "perceived": str(st.perceived),
        }
        failed = live.failed
        if failed is not None:
            ended = live.ended.is_set() and live.error is None
            self.health.level = 0 if ended else 2
            self.health.message = "recording finished" if ended else failed

    # --------------------------------------------------------------------- the image topics
    def _sync_changed(self, cfg: SyncConfig) -> None:
        self.sync.cfg = cfg

    def _on_left(self, msg: Image) -> None:
        self._run(
            self.sync.add_left(convert.stamp_to_s(msg.header.stamp), convert.image_array(msg))
        )

    def _on_right(self, msg: Image) -> None:
        self._run(
            self.sync.add_right(convert.stamp_to_s(msg.header.stamp), convert.image_array(msg))
        )

    def _run(self, frames: list[StereoFrame]) -> None:
        for frame in frames:
            if frame.right is None and self.perception.mono is None:
                self.mono_frames += 1  # no right image: no stereo depth for this exposure
                continue
            t0 = time.perf_counter()
            obs = self.process(frame)
            self._publish(obs)
            self.health.stats.record(time.perf_counter() - t0)
        self.health.extra = {
            "paired": str(self.sync.paired),
            "left_without_right": str(self.sync.left_alone),
            "right_dropped": str(self.sync.right_dropped),
            "route": self.perception.cfg.route,
        }
        self.health.level = 1 if self.sync.left_alone else 0

    def process(self, frame: StereoFrame) -> FishObservations:
        """The perception stage on one pair (the runtime's ``Perception.step``)."""
        return self.perception.step(frame).observations

    def _publish(self, obs: FishObservations) -> None:
        self._pub.publish(fill_message(PointCloud2(), convert.observation_cloud(obs)))

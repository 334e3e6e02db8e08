"""The fishaware ROS 2 nodes: thin adapters around the same core objects the runtime uses.

Each node wires its publishers, subscriptions, timers and parameters in the constructor and
keeps callbacks to "convert in, call the core, convert out". The cores are passed in (built by
``bridge.ros.launch`` from the config), so a test can hand a node any detector or link.

- ``stereo_source`` (``StereoSource``): left/right ``Image`` + ``CameraInfo``, ``/clock``.
- ``perception`` (in ``bridge.ros.perception_node``): the perception stage
  (detector, ByteTrack, the configured depth route) on both images, from the image topics or
  read directly from a recording; the observation cloud out.
- ``fish_tracker`` (``FishTracker`` + ``PoseHistory``): observations and odometry in, the
  fish cloud and markers out (the markers' standoff follows the planner's k_BL).
- ``planner`` (``Planner`` + ``MissionTracker``): fish and odometry in, ``TwistStamped`` and
  ``Path`` out.
- ``mavlink_bridge`` (a ``VehicleLink``): ``TwistStamped`` in, ``Odometry`` out.
- ``annotated_image``: left image and observations in, the annotated image out.

Every node publishes its health (rate, processing time, counts) on ``/diagnostics`` at 1 Hz.
"""

from __future__ import annotations

import bisect
import threading
import time
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_event_handler import ParameterEventHandler
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from visualization_msgs.msg import MarkerArray

from bridge.ros import common, convert
from bridge.ros.messages import fill_message
from bridge.ros.params import ConfigParameters
from estimation.config import EstimationConfig
from estimation.forecast import predict
from estimation.pose_history import PoseHistory
from estimation.tracker import FishTracker
from fishaware.mission import MissionConfig, MissionTracker
from fishaware.rig import StereoRigConfig, VehicleBodyConfig
from fishaware.types import FishObservations, FishTracks, StereoFrame, VehicleState
from perception.calibration import StereoCalibration
from planner.config import PlannerConfig
from planner.mpc import Planner


class StereoSourceNode(Node):
    """Publishes a recording's stereo pairs with identical stamps, camera_info and ``/clock``.

    Args:
        frames: the frames to publish (e.g. a ``StereoSource``), in order.
        calib: calibration for camera_info (``StereoCalibration.from_rig`` for the ideal rig).
        rate_hz: publishing rate (the recording's fps for real time), Hz.
        publish_clock: publish each frame's stamp on ``/clock`` (sim time for the graph).
    """

    def __init__(
        self,
        frames: Iterator[StereoFrame],
        calib: StereoCalibration,
        rate_hz: float,
        publish_clock: bool = True,
        name: str = "stereo_source",
    ) -> None:
        super().__init__(name)
        self._frames = iter(frames)
        self.calib = calib
        self.publish_clock = publish_clock
        self.done = threading.Event()
        self._left = self.create_publisher(Image, common.LEFT_IMAGE, common.IMAGE_QOS)
        self._right = self.create_publisher(Image, common.RIGHT_IMAGE, common.IMAGE_QOS)
        self._left_info = self.create_publisher(CameraInfo, common.LEFT_INFO, common.INFO_QOS)
        self._right_info = self.create_publisher(CameraInfo, common.RIGHT_INFO, common.INFO_QOS)
        self._clock_pub = self.create_publisher(Clock, "/clock", common.STATE_QOS)
        self.health = common.Health(self, name)
        self.create_timer(1.0 / rate_hz, self._tick)

    def _tick(self) -> None:
        if self.done.is_set():
            return
        frame = next(self._frames, None)
        if frame is None:
            self.done.set()
            self.health.message = "recording finished"
            return
        t0 = time.perf_counter()
        stamp_s = frame.stamp_s if self.publish_clock else common.now_s(self)
        if self.publish_clock:
            clock = Clock()
            fill_message(clock, {"clock": convert.stamp(stamp_s)})
            self._clock_pub.publish(clock)
        publish_stereo(self, frame, stamp_s, self.calib)
        self.health.stats.record(time.perf_counter() - t0)

    def publish_frame(self, frame: StereoFrame, stamp_s: float) -> None:
        """Publish one frame now (for callers that drive the source themselves)."""
        publish_stereo(self, frame, stamp_s, self.calib)


def camera_infos(calib: StereoCalibration, stamp_s: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """Left and right CameraInfo dicts of a calibration (K, D, rectification R1/R2, P1/P2)."""
    w, h = calib.image_width_px, calib.image_height_px
    R1, R2, P1, P2 = calib.R1, calib.R2, calib.P1, calib.P2
    if R1 is None or R2 is None or P1 is None or P2 is None:  # StereoCalibration sets them
        raise ValueError("camera_info: expected a rectified calibration (R1 R2 P1 P2), found none")
    left = convert.camera_info(stamp_s, convert.CAMERA_FRAME, w, h, calib.K1, calib.D1, R1, P1)
    right = convert.camera_info(
        stamp_s, convert.CAMERA_RIGHT_FRAME, w, h, calib.K2, calib.D2, R2, P2
    )
    return left, right


def publish_stereo(node: Any, frame: StereoFrame, stamp_s: float, calib: StereoCalibration) -> None:
    """Publish both images of ``frame`` with the same stamp, then both camera_infos."""
    node._left.publish(
        fill_message(Image(), convert.image(stamp_s, convert.CAMERA_FRAME, frame.left))
    )
    if frame.right is not None:
        node._right.publish(
            fill_message(Image(), convert.image(stamp_s, convert.CAMERA_RIGHT_FRAME, frame.right))
        )
    left, right = camera_infos(calib, stamp_s)
    node._left_info.publish(fill_message(CameraInfo(), left))
    node._right_info.publish(fill_message(CameraInfo(), right))


class FishTrackerNode(Node):
    """Tracks fish in world NED from observations and the vehicle poses at their stamps.

    The markers' standoff sphere is drawn with the planner's k_BL, which has one source of
    truth: the planner node's ``standoff_body_lengths`` parameter. The node starts from the
    planner config's value, asks the planner for its current one (``get_parameters``, until it
    answers), and follows each change the planner announces on ``/parameter_events``.

    Args:
        cfg: tracker and pose history settings.
        rig: camera mount (``T_body_cam``).
        standoff_body_lengths: the planner config's k_BL, used until the planner answers.
        planner_node: the planner node whose ``standoff_body_lengths`` the markers follow.
        pose_wait_s: how long an observation newer than the newest odometry waits for the
            pose at its stamp, s (see ``_release``).
    """

    def __init__(
        self,
        cfg: EstimationConfig,
        rig: StereoRigConfig,
        standoff_body_lengths: float,
        name: str = "fish_tracker",
        planner_node: str = "planner",
        pose_wait_s: float = 0.5,
    ) -> None:
        super().__init__(name)
        self.params = ConfigParameters(self, EstimationConfig, cfg, section="estimation")
        value = self.params.value
        self.tracker = FishTracker(value.tracker, rig.T_body_cam())
        self.history = PoseHistory(value.pose_history)
        self.pose_wait_s = pose_wait_s
        self._pending: list[FishObservations] = []  # waiting for the pose at their stamp
        self.waited_s = 0.0
        self.standoff_body_lengths = float(standoff_body_lengths)
        self.planner_k_source = "planner config"
        self._param_events = ParameterEventHandler(self)
        self._k_handle = self._param_events.add_parameter_callback(
            "standoff_body_lengths", planner_node, self._on_planner_k
        )
        self._k_client = self.create_client(GetParameters, f"{planner_node}/get_parameters")
        self._k_future: Any = None
        self._k_timer = self.create_timer(0.5, self._ask_planner_k)
        self._cloud = self.create_publisher(PointCloud2, common.FISH, common.STATE_QOS)
        self._markers = self.create_publisher(MarkerArray, common.FISH_MARKERS, common.STATE_QOS)
        self.create_subscription(PointCloud2, common.OBSERVATIONS, self._on_obs, common.STATE_QOS)
        self.create_subscription(Odometry, common.ODOMETRY, self._on_odom, common.STATE_QOS)
        self.create_timer(0.1, lambda: self._release(common.now_s(self)))  # no odometry: give up
        self.health = common.Health(self, name)

    def _on_planner_k(self, param: ParameterMsg) -> None:
        value = parameter_value_to_python(param.value)
        if not isinstance(value, float):
            return
        self.standoff_body_lengths = value
        self.planner_k_source = "planner parameter event"
        self._k_timer.cancel()  # type: ignore[no-untyped-call]  # an announced change is newer than any answer still to come

    def _ask_planner_k(self) -> None:
        if self._k_future is not None or not self._k_client.service_is_ready():
            return
        req = GetParameters.Request()
        req.names = ["standoff_body_lengths"]
        self._k_future = self._k_client.call_async(req)
        self._k_future.add_done_callback(self._got_planner_k)

    def _got_planner_k(self, future: Any) -> None:
        self._k_future = None
        reply = None if future.exception() is not None else future.result()
        values = [] if reply is None else reply.values
        if values and values[0].type == ParameterType.PARAMETER_DOUBLE:
            if not self._k_timer.is_canceled():  # type: ignore[no-untyped-call]
                self.standoff_body_lengths = float(values[0].double_value)
                self.planner_k_source = "planner get_parameters"
            self._k_timer.cancel()  # type: ignore[no-untyped-call]

    def _on_odom(self, msg: Odometry) -> None:
        self.history.add_state(convert.vehicle_state_from_odometry(msg))
        self._release(common.now_s(self))

    def _on_obs(self, msg: PointCloud2) -> None:
        obs = convert.observations_from_cloud(msg)
        bisect.insort(self._pending, obs, key=lambda o: o.stamp_s)
        self._release(common.now_s(self))

    def _release(self, now_s: float) -> None:
        """Track the waiting observations the pose history now covers, oldest first.

        An observation is usually newer than the newest odometry when it arrives (the image
        was exposed after the last telemetry the bridge forwarded), and the pose history
        extrapolates only ``future_tolerance_s``; tracking it at once would drop it as
        ``frame_no_pose``. So it waits for the odometry that brackets its stamp, for at most
        ``pose_wait_s`` (then the tracker decides, and counts a refusal).
        """
        span = self.history.span_s
        newest_s = -np.inf if span is None else span[1]
        while self._pending:
            obs = self._pending[0]
            if obs.stamp_s > newest_s and now_s - obs.stamp_s < self.pose_wait_s:
                return
            self._pending.pop(0)
            self.waited_s = max(0.0, now_s - obs.stamp_s)
            self._track(obs, max(now_s, obs.stamp_s))

    def _track(self, obs: FishObservations, now_s: float) -> None:
        t0 = time.perf_counter()
        tracks = self.tracker.step(obs, self.history, now_s)
        self.publish(tracks)
        self.health.stats.record(time.perf_counter() - t0)
        self.health.extra = {
            "tracks": str(len(tracks)),
            "rejected": str({k: v for k, v in self.tracker.rejected.items() if v}),
            "pose_history_rejected": str({k: v for k, v in self.history.rejected.items() if v}),
            "waited_for_pose_ms": f"{1e3 * self.waited_s:.1f}",
            "marker_k_BL": f"{self.standoff_body_lengths:g} ({self.planner_k_source})",
        }

    def publish(self, tracks: FishTracks) -> None:
        """Fish cloud and markers of ``tracks``."""
        k = self.standoff_body_lengths
        self._cloud.publish(fill_message(PointCloud2(), convert.fish_cloud(tracks)))
        self._markers.publish(fill_message(MarkerArray(), convert.fish_markers(tracks, k)))


class PlannerNode(Node):
    """Plans at a fixed rate from the latest fish and odometry; ``k_BL`` changes at run time."""

    RUNTIME = (
        "standoff_body_lengths", "hard_min_body_lengths", "sigma_multiplier",
        "max_speed_horizontal_m_s", "max_speed_vertical_m_s", "slowdown_start_body_lengths",
    )  # fmt: skip

    def __init__(
        self,
        cfg: PlannerConfig,
        body: VehicleBodyConfig,
        mission: MissionConfig,
        rate_hz: float = 10.0,
        fish_timeout_s: float = 1.0,
        name: str = "planner",
    ) -> None:
        super().__init__(name)
        self.params = ConfigParameters(self, PlannerConfig, cfg, self.RUNTIME, section="planner")
        self.mission_cfg = mission
        self.body = body
        self.fish_timeout_s = fish_timeout_s
        self.planner = Planner(self.params.value, body)
        self.params.on_change(self._config_changed)
        self._lock = threading.Lock()
        self.state: VehicleState | None = None
        self.tracks: FishTracks | None = None
        self.mission: MissionTracker | None = None
        self.last_result: Any = None
        self._cmd = self.create_publisher(TwistStamped, common.CMD_VEL, common.COMMAND_QOS)
        self._path = self.create_publisher(Path, common.PLAN, common.STATE_QOS)
        self.create_subscription(PointCloud2, common.FISH, self._on_fish, common.STATE_QOS)
        self.create_subscription(Odometry, common.ODOMETRY, self._on_odom, common.STATE_QOS)
        self.health = common.Health(self, name)
        self.create_timer(1.0 / rate_hz, self._tick)

    def _config_changed(self, cfg: PlannerConfig) -> None:
        with self._lock:  # the next tick plans with the new standoff
            self.planner = Planner(cfg, self.body)

    def _on_fish(self, msg: PointCloud2) -> None:
        self.tracks = convert.tracks_from_fish_cloud(msg)

    def _on_odom(self, msg: Odometry) -> None:
        self.state = convert.vehicle_state_from_odometry(msg)
        if self.mission is None:
            self.mission = MissionTracker(
                self.mission_cfg, self.state.position_m, self.state.stamp_s, self.state.yaw_rad
            )

    def _tick(self) -> None:
        state, mission = self.state, self.mission
        if state is None or mission is None:
            self.health.message = "waiting for odometry"
            return
        now_s = max(common.now_s(self), state.stamp_s)
        t0 = time.perf_counter()
        with self._lock:
            planner = self.planner
        times = planner.horizon_times(now_s)
        tracks = self.tracks
        if tracks is None or now_s - tracks.stamp_s > self.fish_timeout_s:
            tracks = FishTracks.empty(now_s) if tracks is None else tracks
            self.health.level, self.health.message = 1, "no fresh fish tracks"
        else:
            self.health.level, self.health.message = 0, "ok"
        forecast = predict(tracks, np.maximum(times, tracks.stamp_s))
        ref = mission.reference(
            state.position_m, now_s, times, planner.speed_scale(state, forecast, now_s)
        )
        result = planner.solve(state, forecast, ref, now_s)
        self.last_result = result
        self._cmd.publish(
            fill_message(TwistStamped(), convert.twist_stamped(result.command, state.yaw_rad))
        )
        plan = convert.path(now_s, result.path[:, :3], result.path[:, 3])  # north east down yaw
        self._path.publish(fill_message(Path(), plan))
        self.health.stats.record(time.perf_counter() - t0)
        self.health.extra = {
            "status": result.status.value,
            "solve_ms": f"{1e3 * result.solve_time_s:.1f}",
            "k_BL": f"{planner.cfg.standoff_body_lengths:g}",
            "min_clearance_bl": f"{result.min_clearance_bl:.2f}",
            "progress": f"{mission.progress():.3f}",
        }


class MavlinkBridgeNode(Node):
    """Odometry from the vehicle link's telemetry; commands from ``cmd_vel`` to the link.

    Args:
        link: a connected ``bridge.mavlink.link.VehicleLink`` (live, simulated or replay).
        rate_hz: odometry rate, Hz.
        max_age_s: telemetry older than this is not published, s.
        command_timeout_s: no command for this long (on the node's clock: sim time when the
            graph runs on ``/clock``) sends one stop, s.
    """

    def __init__(
        self,
        link: Any,
        rate_hz: float = 20.0,
        max_age_s: float = 0.5,
        command_timeout_s: float = 0.5,
        name: str = "mavlink_bridge",
    ) -> None:
        super().__init__(name)
        self.link = link
        self.max_age_s = max_age_s
        self.command_timeout_s = command_timeout_s
        self._last_cmd_s = -np.inf  # on the node's clock (sim time under --sim)
        self._stopped = True
        self._odom = self.create_publisher(Odometry, common.ODOMETRY, common.STATE_QOS)
        self.create_subscription(TwistStamped, common.CMD_VEL, self._on_cmd, common.COMMAND_QOS)
        self.health = common.Health(self, name)
        self.create_timer(1.0 / rate_hz, self._tick)
        self.commands = 0

    def _on_cmd(self, msg: TwistStamped) -> None:
        self.link.send_velocity(convert.velocity_command_from_twist(msg, "ros"))
        self._last_cmd_s = common.now_s(self)
        self._stopped = False
        self.commands += 1

    def _tick(self) -> None:
        t0 = time.perf_counter()
        if not self._stopped and common.now_s(self) - self._last_cmd_s > self.command_timeout_s:
            self.link.stop()
            self._stopped = True
        state = self.link.latest_state(self.max_age_s)
        if state is None:
            self.health.level, self.health.message = 2, "no fresh telemetry"
            return
        self._odom.publish(fill_message(Odometry(), convert.odometry(state)))
        self.health.level, self.health.message = 0, f"{state.mode} armed={state.armed}"
        self.health.stats.record(time.perf_counter() - t0)
        self.health.extra = {"commands": str(self.commands), "mode": state.mode}


class AnnotatedImageNode(Node):
    """The paper's DepthPlotter: the left image with each fin's id and 3D position drawn.

    Pairs each left image with the observations of the same stamp (either may come first) and
    publishes the annotated copy; needs the left ``camera_info`` for the projection.
    """

    def __init__(self, name: str = "annotated_image") -> None:
        super().__init__(name)
        self._K: np.ndarray | None = None
        self._obs: dict[int, FishObservations] = {}
        self._images: dict[int, Image] = {}
        self._pub = self.create_publisher(Image, common.ANNOTATED, common.IMAGE_QOS)
        self.create_subscription(CameraInfo, common.LEFT_INFO, self._on_info, common.INFO_QOS)
        self.create_subscription(Image, common.LEFT_IMAGE, self._on_image, common.IMAGE_QOS)
        self.create_subscription(PointCloud2, common.OBSERVATIONS, self._on_obs, common.STATE_QOS)
        self.health = common.Health(self, name)

    @staticmethod
    def _key(stamp: TimeMsg) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    def _on_info(self, msg: CameraInfo) -> None:
        self._K = np.asarray(msg.p, dtype=float).reshape(3, 4)[:, :3]

    def _on_image(self, msg: Image) -> None:
        key = self._key(msg.header.stamp)
        self._images[key] = msg
        self._draw(key)
        for k in sorted(self._images)[:-4]:
            del self._images[k]

    def _on_obs(self, msg: PointCloud2) -> None:
        key = self._key(msg.header.stamp)
        self._obs[key] = convert.observations_from_cloud(msg)
        self._draw(key)
        for k in sorted(self._obs)[:-4]:
            del self._obs[k]

    def _draw(self, key: int) -> None:
        if key not in self._images or key not in self._obs or self._K is None:
            return
        t0 = time.perf_counter()
        msg, obs = self._images.pop(key), self._obs.pop(key)
        img = np.array(convert.image_array(msg), dtype=np.uint8)
        if img.ndim == 2:
            img = np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
        annotate(img, obs, self._K)
        d = convert.image(convert.stamp_to_s(msg.header.stamp), msg.header.frame_id, img)
        self._pub.publish(fill_message(Image(), d))
        self.health.stats.record(time.perf_counter() - t0)


#: Colour of the annotations (BGR yellow; a camera image rarely has pure B = 0, G = R = 255).
ANNOTATION_BGR = (0, 255, 255)


def annotate(img: np.ndarray, obs: FishObservations, K: np.ndarray) -> np.ndarray:
    """Draw each fin onto ``img``: a ring at its projection, its 2D id and 3D position.

    The label is ``#id x, y, z m`` in the left optical frame (x right, y down, z forward), the
    paper's DepthPlotter overlay. Fins behind the camera or not finite are skipped.

    Args:
        img: (H, W, 3) BGR image, drawn on in place.
        obs: the observations of this image.
        K: (3, 3) projection of the left camera (camera_info ``P[:, :3]``).

    Returns:
        ``img``.
    """
    scale = max(1, img.shape[1] // 640)
    for p, tid in zip(obs.position_m, obs.track_id, strict=True):
        if not np.all(np.isfinite(p)) or p[2] <= 0:
            continue
        u, v, w = K @ p
        c = (round(float(u / w)), round(float(v / w)))
        cv2.circle(img, c, 6 * scale, ANNOTATION_BGR, 2 * scale, cv2.LINE_8)
        text = f"#{int(tid)} {p[0]:+.2f}, {p[1]:+.2f}, {p[2]:.2f} m"
        org = (c[0] + 10 * scale, c[1] + 4 * scale)
        font = cv2.FONT_HERSHEY_SIMPLEX
        cv2.putText(img, text, org, font, 0.4 * scale, ANNOTATION_BGR, scale, cv2.LINE_8)
    return img

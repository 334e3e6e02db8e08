"""What every fishaware node shares: topic names, QoS profiles, the clock and per-node health.

Topics follow REP-105 frames (``odom`` ENU, ``base_link`` FLU, ``camera_*_optical_frame``);
the names match the MCAP recorder's (``bridge.recording.TOPICS``), plus the camera topics.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from bridge.ros import convert
from bridge.ros.messages import fill_message

LEFT_IMAGE = "/fishaware/stereo/left/image_raw"
RIGHT_IMAGE = "/fishaware/stereo/right/image_raw"
LEFT_INFO = "/fishaware/stereo/left/camera_info"
RIGHT_INFO = "/fishaware/stereo/right/camera_info"
OBSERVATIONS = "/fishaware/observations"
FISH = "/fishaware/fish"
FISH_MARKERS = "/fishaware/fish_markers"
ODOMETRY = "/fishaware/odometry"
CMD_VEL = "/fishaware/cmd_vel"
PLAN = "/fishaware/plan"
#: The controller's decision every tick (DiagnosticArray: kind, mode, reason), as recorded.
STATUS = "/fishaware/status"
ANNOTATED = "/fishaware/stereo/left/annotated"
DIAGNOSTICS = "/diagnostics"


def _qos(**policies: Any) -> QoSProfile:
    """A QoS profile (rclpy's constructor takes untyped keyword arguments)."""
    return QoSProfile(**policies)  # type: ignore[no-untyped-call]


#: Images: reliable (a lost right image is a lost measurement), shallow (old frames are useless).
IMAGE_QOS = _qos(history=HistoryPolicy.KEEP_LAST, depth=4, reliability=ReliabilityPolicy.RELIABLE)
#: camera_info: reliable, latched so a late subscriber gets the calibration at once.
INFO_QOS = _qos(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Per-frame results and state: reliable, a few deep.
STATE_QOS = _qos(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE)
#: Observations into the controller: reliable and deep (every frame counts for the tracker).
OBSERVATION_QOS = _qos(
    history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE
)
#: Commands: only the newest matters.
COMMAND_QOS = _qos(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)


@dataclass
class RateStats:
    """Output rate and processing time of one node over a sliding window of wall time.

    Args:
        window_s: how far back the rate is measured, s.
    """

    window_s: float = 5.0

    def __post_init__(self) -> None:
        self._times: deque[float] = deque()
        self._work: deque[float] = deque(maxlen=200)
        self.count = 0

    def record(self, work_s: float, wall_s: float | None = None) -> None:
        """One output produced after ``work_s`` seconds of processing."""
        now = time.monotonic() if wall_s is None else wall_s
        self._times.append(now)
        self._work.append(work_s)
        self.count += 1
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()

    def rate_hz(self) -> float:
        """Outputs per second over the window (0 with fewer than two)."""
        if len(self._times) < 2 or self._times[-1] <= self._times[0]:
            return 0.0
        return (len(self._times) - 1) / (self._times[-1] - self._times[0])

    def work_ms(self) -> float:
        """Mean processing time per output, ms."""
        return 1e3 * sum(self._work) / len(self._work) if self._work else 0.0

    def values(self) -> dict[str, str]:
        """Key/values for a DiagnosticStatus."""
        return {
            "outputs": str(self.count),
            "rate_hz": f"{self.rate_hz():.2f}",
            "work_ms": f"{self.work_ms():.2f}",
        }


def diagnostics(
    stamp_s: float, node_name: str, level: int, message: str, values: dict[str, str]
) -> dict[str, object]:
    """One node's DiagnosticArray dict (name ``fishaware/<node>``)."""
    return convert.diagnostic_array(
        stamp_s, [(f"fishaware/{node_name}", convert.status_value(level), message, values)]
    )


def now_s(node: Node) -> float:
    """The node's ROS clock, s (sim time when the node runs with ``use_sim_time``)."""
    return float(node.get_clock().now().nanoseconds) * 1e-9


class Health:
    """A node's RateStats published as a DiagnosticArray at 1 Hz (of the node's clock)."""

    def __init__(self, node: Node, name: str) -> None:
        self.node, self.name = node, name
        self.stats = RateStats()
        self.level, self.message = 0, "ok"
        self.extra: dict[str, str] = {}
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STATE_QOS)
        node.create_timer(1.0, self.publish)

    def publish(self) -> None:
        """Publish the current rate, work time, level, message and extra values."""
        values = {**self.stats.values(), **self.extra}
        d = diagnostics(now_s(self.node), self.name, self.level, self.message, values)
        self._pub.publish(fill_message(DiagnosticArray(), d))

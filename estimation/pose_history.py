"""Vehicle pose history: the pose at an image's stamp, interpolated, never "the latest".

Telemetry arrives as ``VehicleState`` (T_world_body at a stamp). Images are exposed earlier than
their results arrive (the paper's stereo pipeline: 0.88 s latency), so each observation must be
paired with the pose at its own stamp: SLERP for the attitude and linear interpolation for the
position between the two poses that bracket the stamp. An observation older than the buffer, in
a gap of the telemetry, or newer than the newest pose by more than a small tolerance is refused
with a counted reason, never paired with a wrong pose.
"""

from __future__ import annotations

import bisect
from collections import Counter, deque

import numpy as np

from estimation.config import PoseHistoryConfig
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import VehicleState

REASON_EMPTY = "pose_history_empty"
REASON_TOO_OLD = "pose_older_than_buffer"
REASON_FUTURE = "pose_from_future"
REASON_GAP = "pose_gap_too_large"
REASON_BAD_STAMP = "pose_stamp_not_finite"
REASON_TELEMETRY_OUT_OF_ORDER = "telemetry_out_of_order"
REASON_TELEMETRY_DUPLICATE = "telemetry_duplicate"


class PoseHistory:
    """Bounded, time-ordered buffer of T_world_body, queried at image stamps.

    Attributes:
        rejected: counts of refused telemetry samples and lookups, by reason.
    """

    def __init__(self, cfg: PoseHistoryConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else PoseHistoryConfig()
        self._stamps: deque[float] = deque()
        self._poses: deque[Pose] = deque()
        self.rejected: Counter[str] = Counter()

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def span_s(self) -> tuple[float, float] | None:
        """Stamps of the oldest and newest pose held, s, or None when empty."""
        if not self._stamps:
            return None
        return self._stamps[0], self._stamps[-1]

    def add_state(self, state: VehicleState) -> bool:
        """Record the pose of one telemetry message at its ``stamp_s``; see ``add``."""
        return self.add(state.stamp_s, state.pose)

    def add(self, stamp_s: float, T_world_body: Pose) -> bool:
        """Record T_world_body at ``stamp_s``.

        Samples must arrive in time order: an older one is counted as
        ``telemetry_out_of_order`` and one at the newest stamp as ``telemetry_duplicate``;
        both are dropped. Returns whether the sample was kept.
        """
        if (T_world_body.parent, T_world_body.child) != (Frame.WORLD_NED, Frame.BODY_FRD):
            raise ValueError(
                "PoseHistory.add: expected T_world_ned_body_frd, found "
                f"T_{T_world_body.parent.value}_{T_world_body.child.value}"
            )
        if not np.isfinite(stamp_s):
            self.rejected[REASON_BAD_STAMP] += 1
            return False
        if self._stamps:
            if stamp_s < self._stamps[-1]:
                self.rejected[REASON_TELEMETRY_OUT_OF_ORDER] += 1
                return False
            if stamp_s == self._stamps[-1]:
                self.rejected[REASON_TELEMETRY_DUPLICATE] += 1
                return False
        self._stamps.append(float(stamp_s))
        self._poses.append(T_world_body)
        oldest = stamp_s - self.cfg.duration_s
        while len(self._stamps) > self.cfg.max_samples or (
            len(self._stamps) > 2 and self._stamps[1] <= oldest
        ):
            self._stamps.popleft()
            self._poses.popleft()
        return True

    def latest(self) -> Pose | None:
        """The newest pose held (for comparison only: images need ``at``)."""
        return self._poses[-1] if self._poses else None

    def at(self, stamp_s: float) -> Pose | None:
        """T_world_body at ``stamp_s``, or None (with the reason counted in ``rejected``).

        Between two poses: SLERP of the attitude, linear position. Up to
        ``future_tolerance_s`` past the newest pose: extrapolated from the last two poses.
        """
        reason = self._refusal(stamp_s)
        if reason is not None:
            self.rejected[reason] += 1
            return None
        stamps = self._stamps
        if stamp_s >= stamps[-1]:
            if len(stamps) == 1 or stamp_s == stamps[-1]:
                return self._poses[-1]
            i = len(stamps) - 1
        else:
            i = bisect.bisect_right(stamps, stamp_s)  # stamps[i-1] <= stamp_s < stamps[i]
            if stamps[i - 1] == stamp_s:
                return self._poses[i - 1]
        t0, t1 = stamps[i - 1], stamps[i]
        alpha = (stamp_s - t0) / (t1 - t0)
        return self._poses[i - 1].interpolate(self._poses[i], alpha)

    def _refusal(self, stamp_s: float) -> str | None:
        if not np.isfinite(stamp_s):
            return REASON_BAD_STAMP
        if not self._stamps:
            return REASON_EMPTY
        stamps = self._stamps
        if stamp_s < stamps[0]:
            return REASON_TOO_OLD
        if stamp_s > stamps[-1] + self.cfg.future_tolerance_s:
            return REASON_FUTURE
        if stamp_s > stamps[-1]:
            if len(stamps) > 1 and stamps[-1] - stamps[-2] > self.cfg.max_gap_s:
                return REASON_GAP
            return None
        i = bisect.bisect_right(stamps, stamp_s)
        if i < len(stamps) and stamps[i] - stamps[i - 1] > self.cfg.max_gap_s:
            return REASON_GAP
        return None

    def T_world_cam(self, stamp_s: float, T_body_cam: Pose) -> Pose | None:
        """T_world_cam = T_world_body(stamp_s) @ T_body_cam, or None if the pose is refused."""
        T_world_body = self.at(stamp_s)
        return None if T_world_body is None else T_world_body @ T_body_cam

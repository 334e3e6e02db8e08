"""Open-loop mission follower: flies the mission's reference and ignores the fish.

This is the fish-unaware baseline. It asks ``fishaware.mission.MissionTracker`` for the
reference, feeds its path velocity forward, corrects the error to the vehicle's projection on
the path (cross-track and, for station keeping, the offset to the station) proportionally, and
turns toward the reference heading.
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import Frame, wrap_angle
from fishaware.mission import MissionTracker
from fishaware.types import MissionReference, VehicleState, VelocityCommand
from sim_tests.scenario import FollowerConfig


class PathFollower:
    """Proportional path follower around a ``MissionTracker``.

    Args:
        cfg: gains and speed cap.
        tracker: the mission's progress tracker (updated by every ``command`` call).
    """

    def __init__(self, cfg: FollowerConfig, tracker: MissionTracker) -> None:
        self.cfg = cfg
        self.tracker = tracker
        self.last_reference: MissionReference | None = None

    def command(self, state: VehicleState, now_s: float) -> VelocityCommand:
        """The body-frame velocity command for the vehicle state at ``now_s``."""
        pos = state.position_m
        ref = self.tracker.reference(pos, now_s, np.array([now_s, now_s + 1.0]))
        self.last_reference = ref
        on_path = self.tracker.point_at(np.array([self.tracker.progress_s_m]))[0][0]
        if not np.any(ref.velocity_m_s[0]):
            # The reference has stopped (end of the path, or a station): go to the end point.
            on_path = self.tracker.path[-1]
        v = ref.velocity_m_s[0] + self.cfg.cross_track_gain_1_s * (on_path - pos)
        horiz = float(np.hypot(v[0], v[1]))
        if horiz > self.cfg.max_speed_m_s:
            v[:2] *= self.cfg.max_speed_m_s / horiz
        yaw_err = float(wrap_angle(ref.yaw_rad[0] - state.yaw_rad))
        cmd = VelocityCommand(
            now_s, Frame.WORLD_NED, v, self.cfg.yaw_gain_1_s * yaw_err, "open_loop"
        )
        return cmd.in_body(state.yaw_rad)

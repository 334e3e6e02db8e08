"""Estimation: vehicle pose history, camera-to-world transforms, the 3D fish Kalman tracker."""

from estimation.config import EstimationConfig, PoseHistoryConfig, TrackerConfig
from estimation.forecast import predict
from estimation.pose_history import PoseHistory
from estimation.tracker import FishTracker

__all__ = [
    "EstimationConfig",
    "FishTracker",
    "PoseHistory",
    "PoseHistoryConfig",
    "TrackerConfig",
    "predict",
]

"""The one place where fishaware's NED/FRD types become ROS 2 messages (ENU/FLU, REP-103/105).

Functions return plain dicts shaped exactly like the ROS message (field names as in the .msg
files), so the same conversion feeds both the MCAP recorder (``mcap_ros2`` serialises dicts)
and the rclpy nodes (``fill_message`` copies a dict into a message object). No rclpy import here.

Frame names (REP-105): world ``odom`` (ENU), vehicle ``base_link`` (FLU), left camera
``camera_left_optical_frame`` (optical: x right, y down, z forward).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fishaware.frames import R_ENU_NED, R_FLU_FRD, FloatArray, ned_to_enu
from fishaware.pose import matrix_to_quat
from fishaware.types import FishObservations, FishTracks, VehicleState, VelocityCommand

WORLD_FRAME = "odom"
BODY_FRAME = "base_link"
CAMERA_FRAME = "camera_left_optical_frame"

# PointCloud2 layout of the fish cloud: (name, offset, datatype); FLOAT32 = 7, UINT32 = 6.
FISH_CLOUD_FIELDS: tuple[tuple[str, int, int], ...] = (
    ("x", 0, 7),
    ("y", 4, 7),
    ("z", 8, 7),
    ("vx", 12, 7),
    ("vy", 16, 7),
    ("vz", 20, 7),
    ("id", 24, 6),
    ("body_length", 28, 7),
    ("sigma", 32, 7),
)
FISH_CLOUD_POINT_STEP = 36
FISH_CLOUD_DTYPE = np.dtype(
    {
        "names": [f[0] for f in FISH_CLOUD_FIELDS],
        "formats": ["<f4"] * 6 + ["<u4", "<f4", "<f4"],
        "offsets": [f[1] for f in FISH_CLOUD_FIELDS],
        "itemsize": FISH_CLOUD_POINT_STEP,
    }
)


def stamp(stamp_s: float) -> dict[str, int]:
    """builtin_interfaces/Time from seconds."""
    ns = round(stamp_s * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def stamp_to_s(msg_stamp: Any) -> float:
    """Seconds from a builtin_interfaces/Time (dict or message)."""
    sec = msg_stamp["sec"] if isinstance(msg_stamp, dict) else msg_stamp.sec
    nsec = msg_stamp["nanosec"] if isinstance(msg_stamp, dict) else msg_stamp.nanosec
    return float(sec) + float(nsec) * 1e-9


def header(stamp_s: float, frame_id: str) -> dict[str, Any]:
    """std_msgs/Header."""
    return {"stamp": stamp(stamp_s), "frame_id": frame_id}


def _vec(v: FloatArray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat(R: FloatArray) -> dict[str, float]:
    w, x, y, z = matrix_to_quat(R)
    return {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}


def R_enu_flu(R_ned_frd: FloatArray) -> FloatArray:
    """ROS attitude from the autopilot's: R_enu_flu = R_enu_ned R_ned_frd R_frd_flu."""
    return R_ENU_NED @ np.asarray(R_ned_frd) @ R_FLU_FRD


def odometry(state: VehicleState) -> dict[str, Any]:
    """nav_msgs/Odometry: pose in ``odom`` (ENU), twist in ``base_link`` (FLU) as REP-105 asks."""
    R = state.pose.rotation
    v_body_frd = R.T @ state.velocity_m_s
    pos_var = 0.01 if state.position_valid else 1e6  # unknown horizontal position: huge variance
    pose_cov = np.diag([pos_var, pos_var, 0.0025, 0.003, 0.003, 0.003]).reshape(-1)
    return {
        "header": header(state.stamp_s, WORLD_FRAME),
        "child_frame_id": BODY_FRAME,
        "pose": {
            "pose": {
                "position": _vec(ned_to_enu(state.position_m)),
                "orientation": _quat(R_enu_flu(R)),
            },
            "covariance": [float(c) for c in pose_cov],
        },
        "twist": {
            "twist": {
                "linear": _vec(R_FLU_FRD @ v_body_frd),
                "angular": {"x": 0.0, "y": 0.0, "z": -float(state.yaw_rate_rad_s)},
            },
            "covariance": [0.0] * 36,
        },
    }


def twist_stamped(cmd: VelocityCommand, yaw_rad: float) -> dict[str, Any]:
    """geometry_msgs/TwistStamped in ``base_link`` (FLU); NED yaw rate becomes -angular.z."""
    body = cmd.in_body(yaw_rad)
    return {
        "header": header(cmd.stamp_s, BODY_FRAME),
        "twist": {
            "linear": _vec(R_FLU_FRD @ body.velocity_m_s),
            "angular": {"x": 0.0, "y": 0.0, "z": -float(cmd.yaw_rate_rad_s)},
        },
    }


def fish_cloud_array(tracks: FishTracks) -> np.ndarray[Any, np.dtype[np.void]]:
    """Structured array with the fish cloud's fields, positions and velocities in ENU."""
    arr = np.zeros(len(tracks), dtype=FISH_CLOUD_DTYPE)
    p = ned_to_enu(tracks.position_m)
    v = ned_to_enu(tracks.velocity_m_s)
    for i, name in enumerate(("x", "y", "z")):
        arr[name] = p[:, i]
        arr["v" + name] = v[:, i]
    arr["id"] = tracks.track_id.astype(np.uint32)
    arr["body_length"] = tracks.body_length_m
    # sigma: 1-sigma horizontal-equivalent position uncertainty, sqrt(trace(P_pos) / 3), m.
    arr["sigma"] = np.sqrt(np.trace(tracks.cov[:, :3, :3], axis1=1, axis2=2) / 3.0)
    return arr


def fish_cloud(tracks: FishTracks) -> dict[str, Any]:
    """sensor_msgs/PointCloud2 of the tracked fish in ``odom`` (fields: FISH_CLOUD_FIELDS)."""
    arr = fish_cloud_array(tracks)
    return {
        "header": header(tracks.stamp_s, WORLD_FRAME),
        "height": 1,
        "width": len(arr),
        "fields": [
            {"name": n, "offset": o, "datatype": d, "count": 1} for n, o, d in FISH_CLOUD_FIELDS
        ],
        "is_bigendian": False,
        "point_step": FISH_CLOUD_POINT_STEP,
        "row_step": FISH_CLOUD_POINT_STEP * len(arr),
        "data": arr.tobytes(),
        "is_dense": True,
    }


def observation_cloud(obs: FishObservations) -> dict[str, Any]:
    """sensor_msgs/PointCloud2 (x, y, z, id, sigma) of one frame's fins, camera optical frame."""
    dtype = np.dtype({"names": ["x", "y", "z", "id", "sigma"],
                      "formats": ["<f4", "<f4", "<f4", "<u4", "<f4"],
                      "offsets": [0, 4, 8, 12, 16], "itemsize": 20})  # fmt: skip
    arr = np.zeros(len(obs), dtype=dtype)
    for i, name in enumerate(("x", "y", "z")):
        arr[name] = obs.position_m[:, i]
    arr["id"] = np.maximum(obs.track_id, 0).astype(np.uint32)
    arr["sigma"] = np.sqrt(np.trace(obs.cov_m2, axis1=1, axis2=2) / 3.0)
    fields = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("id", 12, 6), ("sigma", 16, 7)]
    return {
        "header": header(obs.stamp_s, CAMERA_FRAME),
        "height": 1,
        "width": len(arr),
        "fields": [{"name": n, "offset": o, "datatype": d, "count": 1} for n, o, d in fields],
        "is_bigendian": False,
        "point_step": 20,
        "row_step": 20 * len(arr),
        "data": arr.tobytes(),
        "is_dense": True,
    }


def fish_markers(tracks: FishTracks, standoff_body_lengths: float) -> dict[str, Any]:
    """visualization_msgs/MarkerArray: a sphere per fish plus a translucent standoff ring.

    Marker ids are the track ids (sphere) and track id + 1e6 (standoff), so RViz/Foxglove
    update markers in place; a DELETEALL first clears fish that were dropped.
    """
    markers: list[dict[str, Any]] = [{"header": header(tracks.stamp_s, WORLD_FRAME), "action": 3}]
    p = ned_to_enu(tracks.position_m)
    for i, tid in enumerate(tracks.track_id):
        bl = float(tracks.body_length_m[i])
        common = {
            "header": header(tracks.stamp_s, WORLD_FRAME),
            "ns": "fish",
            "type": 2,  # SPHERE
            "action": 0,
            "pose": {"position": _vec(p[i]), "orientation": {"x": 0, "y": 0, "z": 0, "w": 1.0}},
            "frame_locked": False,
        }
        markers.append(
            {
                **common,
                "id": int(tid),
                "scale": {"x": 0.2 * bl, "y": 0.2 * bl, "z": 0.2 * bl},
                "color": {"r": 1.0, "g": 0.5, "b": 0.1, "a": 1.0},
                "lifetime": {"sec": 1, "nanosec": 0},
            }
        )
        d = 2.0 * standoff_body_lengths * bl
        markers.append(
            {
                **common,
                "ns": "standoff",
                "id": int(tid) + 1_000_000,
                "scale": {"x": d, "y": d, "z": d},
                "color": {"r": 0.2, "g": 0.6, "b": 1.0, "a": 0.15},
                "lifetime": {"sec": 1, "nanosec": 0},
            }
        )
    return {"markers": markers}


def diagnostic_array(
    stamp_s: float, statuses: list[tuple[str, int, str, dict[str, str]]]
) -> dict[str, Any]:
    """diagnostic_msgs/DiagnosticArray from ``(name, level 0..3, message, key values)``."""
    return {
        "header": header(stamp_s, ""),
        "status": [
            {
                "level": int(level),
                "name": name,
                "message": message,
                "hardware_id": "fishaware",
                "values": [{"key": k, "value": v} for k, v in values.items()],
            }
            for name, level, message, values in statuses
        ],
    }


def path(stamp_s: float, positions_ned_m: FloatArray, yaw_ned_rad: FloatArray) -> dict[str, Any]:
    """nav_msgs/Path in ``odom`` (ENU) from NED positions (H, 3) and NED yaws (H,)."""
    p = ned_to_enu(positions_ned_m)
    poses = []
    for k in range(len(p)):
        yaw_enu = np.pi / 2.0 - float(yaw_ned_rad[k])
        poses.append(
            {
                "header": header(stamp_s, WORLD_FRAME),
                "pose": {
                    "position": _vec(p[k]),
                    "orientation": {
                        "x": 0.0,
                        "y": 0.0,
                        "z": float(np.sin(yaw_enu / 2)),
                        "w": float(np.cos(yaw_enu / 2)),
                    },
                },
            }
        )
    return {"header": header(stamp_s, WORLD_FRAME), "poses": poses}

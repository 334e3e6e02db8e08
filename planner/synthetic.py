"""Synthetic inputs for the planner: fish forecasts, vehicle states, a closed loop in its model.

Used by the tests, the benchmark and ``fishaware plan-demo``; the real
runtime gets forecasts from ``estimation`` and states from the autopilot instead.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fishaware.frames import FloatArray, Frame
from fishaware.mission import MissionTracker
from fishaware.pose import Pose
from fishaware.types import FishForecast, TrackStatus, VehicleState
from planner.mpc import Planner, PlanResult


def vehicle_state(
    position_m: FloatArray,
    velocity_m_s: FloatArray,
    yaw_rad: float,
    yaw_rate_rad_s: float,
    now_s: float,
) -> VehicleState:
    """A level, armed GUIDED vehicle with a valid position at ``now_s``."""
    pose = Pose.from_rpy(
        0.0, 0.0, yaw_rad, np.asarray(position_m, float), Frame.WORLD_NED, Frame.BODY_FRD
    )
    return VehicleState(
        now_s,
        pose,
        np.asarray(velocity_m_s, float),
        yaw_rate_rad_s,
        True,
        "GUIDED",
        True,
        now_s,
        now_s,
        now_s,
        now_s,
    )


def constant_velocity_forecast(
    position_m: FloatArray,
    velocity_m_s: FloatArray,
    body_length_m: FloatArray,
    times_s: FloatArray,
    now_s: float,
    sigma0_m: float = 0.05,
    sigma_growth_m_s: float = 0.05,
) -> FishForecast:
    """Fish moving at constant velocity from ``position_m`` (n, 3) at ``now_s``.

    The position sigma grows linearly, ``sigma0 + growth * (t - now)``, isotropic.
    """
    p = np.asarray(position_m, float).reshape(-1, 3)
    v = np.asarray(velocity_m_s, float).reshape(-1, 3)
    n, H = len(p), len(times_s)
    dt = np.asarray(times_s) - now_s
    pos = p[:, None, :] + v[:, None, :] * dt[None, :, None]
    sig = sigma0_m + sigma_growth_m_s * dt
    cov = np.zeros((n, H, 3, 3))
    cov[:, :, [0, 1, 2], [0, 1, 2]] = (sig**2)[None, :, None]
    return FishForecast(
        now_s,
        np.asarray(times_s, float),
        np.arange(n, dtype=np.int64),
        pos,
        cov,
        v,
        np.asarray(body_length_m, float).reshape(n),
        np.full(n, int(TrackStatus.CONFIRMED), dtype=np.int64),
    )


def school_around(
    rng: np.random.Generator,
    n: int,
    centre_m: FloatArray,
    inner_m: float,
    outer_m: float,
    speed_m_s: float = 0.2,
    body_length_m: tuple[float, float] = (0.35, 0.5),
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Fish on a shell ``inner..outer`` m around ``centre_m``: positions, velocities, lengths.

    Salmon leave a void around an ROV, so a school is a shell, flattened (vertical spread
    halved), with random headings at ``speed_m_s``.
    """
    d = rng.normal(size=(n, 3))
    d[:, 2] *= 0.5
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(inner_m, outer_m, n)
    pos = np.asarray(centre_m, float) + d * r[:, None]
    heading = rng.uniform(-np.pi, np.pi, n)
    vel = np.stack([np.cos(heading), np.sin(heading), rng.normal(0, 0.1, n)], axis=1) * speed_m_s
    return pos, vel, rng.uniform(*body_length_m, n)


@dataclass(frozen=True, slots=True)
class LoopLog:
    """A closed-loop run: per-tick positions (T, 3), yaw (T,), results, fish distances (T, n)."""

    position_m: FloatArray
    yaw_rad: FloatArray
    results: tuple[PlanResult, ...]
    fish_distance_m: FloatArray


def closed_loop(
    planner: Planner,
    mission: MissionTracker,
    fish_at: Callable[[FloatArray, float], FishForecast],
    position_m: FloatArray,
    yaw_rad: float,
    steps: int,
    now_s: float = 0.0,
) -> LoopLog:
    """Run planner + mission in the planner's own model (exact), one stage per tick.

    ``fish_at(times_s, now_s)`` gives the forecast at the horizon's times. The vehicle applies
    the first planned acceleration (or, for a fallback, jumps to the commanded velocity), so
    the run measures the planner, not a vehicle model.
    """
    model = planner.model
    x = np.concatenate([np.asarray(position_m, float), [yaw_rad], np.zeros(4)])
    pos, yaws, results, dists = [], [], [], []
    for _ in range(steps):
        times = planner.horizon_times(now_s)
        fish = fish_at(times, now_s)
        state = vehicle_state(x[:3], x[4:7], float(x[3]), float(x[7]), now_s)
        scale = planner.speed_scale(state, fish, now_s)
        ref = mission.reference(x[:3], now_s, times, scale)
        res = planner.solve(state, fish, ref, now_s)
        if res.ok:
            x = model.A @ x + model.B @ res.controls[0]
        else:
            x = x.copy()
            x[4:7] = res.command.velocity_m_s
            x[7] = res.command.yaw_rate_rad_s
            x[:3] += planner.cfg.dt_s * x[4:7]
        now_s += planner.cfg.dt_s
        pos.append(x[:3].copy())
        yaws.append(float(x[3]))
        results.append(res)
        f_now = fish_at(np.array([now_s]), now_s)
        dists.append(np.linalg.norm(f_now.position_m[:, 0] - x[:3], axis=1))
    return LoopLog(np.array(pos), np.array(yaws), tuple(results), np.array(dists))

"""Safe commands for when the MPC has no plan it may send: hold, or back away from a fish.

A plan that OSQP did not solve, that arrived over the time budget, or that would cross a fish's
hard minimum is never sent. Instead: if the vehicle is inside the hard minimum of some fish
now, it backs away from the nearest such fish (nearest relative to its hard minimum) at
``back_away_speed_m_s``, slowed so that it closes on no other fish within the approach range
faster than ``approach_speed_m_s``, with the components that would push it past the depth
limits or the net keep-out removed; otherwise it holds (zero velocity, zero yaw rate).
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import FloatArray, Frame
from fishaware.types import FishForecast, VelocityCommand
from planner.config import PlannerConfig
from planner.fish import fish_positions_now


def safe_command(
    position_m: FloatArray,
    fish: FishForecast | None,
    d_hard_m: FloatArray | None,
    now_s: float,
    cfg: PlannerConfig,
    r_vehicle_m: float,
) -> tuple[VelocityCommand, int | None]:
    """The fallback command, and the row of the fish backed away from (None when holding).

    Args:
        position_m: (3,) vehicle position, world NED, m; may be non-finite (then: hold).
        fish: a validated forecast, or None when the fish data cannot be trusted.
        d_hard_m: (n,) hard minimum distances of ``fish``, m.
        now_s: current time, s.
        cfg: planner settings.
        r_vehicle_m: hull radius, m.
    """
    p = np.asarray(position_m, dtype=float)
    if fish is None or d_hard_m is None or len(fish) == 0 or not np.all(np.isfinite(p)):
        return VelocityCommand.stop(now_s, "hold"), None
    f_now = fish_positions_now(fish, now_s)
    rel = p - f_now
    dist = np.linalg.norm(rel, axis=1)
    inside = dist < d_hard_m
    if not np.any(inside) or cfg.back_away_speed_m_s <= 0:
        return VelocityCommand.stop(now_s, "hold"), None
    ratio = np.where(inside, dist / d_hard_m, np.inf)
    i = int(np.argmin(ratio))
    if dist[i] > 1e-6:
        away = rel[i] / dist[i]
    else:  # fish at the vehicle's centre: go against its motion, else straight up
        v = fish.velocity_m_s[i]
        speed = float(np.linalg.norm(v))
        away = -v / speed if speed > 1e-6 else np.array([0.0, 0.0, -1.0])
    vel = cfg.back_away_speed_m_s * away
    if cfg.approach_range_body_lengths > 0:
        # Backing away from one fish must not rush another: within the approach range the
        # closing speed on every other fish stays under approach_speed (slower, or a hold).
        bl = fish.body_length_m
        d_appr = (cfg.approach_range_body_lengths + cfg.fish_extent_body_lengths) * bl + r_vehicle_m
        others = (dist < d_appr) & (np.arange(len(dist)) != i) & (dist > 1e-6)
        if np.any(others):
            toward = -(rel[others] / dist[others, None]) @ away  # closing per unit speed
            fast = toward * cfg.back_away_speed_m_s > cfg.approach_speed_m_s
            if np.any(fast):
                vel *= float(
                    np.min(cfg.approach_speed_m_s / (toward[fast] * cfg.back_away_speed_m_s))
                )
    vel = keep_inside(p, vel, cfg, r_vehicle_m)
    return VelocityCommand(now_s, Frame.WORLD_NED, vel, 0.0, "back_away"), i


def keep_inside(
    position_m: FloatArray, velocity_m_s: FloatArray, cfg: PlannerConfig, r_vehicle_m: float
) -> FloatArray:
    """``velocity_m_s`` without the components that push past a depth limit or the net keep-out."""
    p = np.asarray(position_m, dtype=float)
    vel = np.array(velocity_m_s, dtype=float)
    if (p[2] <= cfg.min_depth_m and vel[2] < 0) or (p[2] >= cfg.max_depth_m and vel[2] > 0):
        vel[2] = 0.0
    c = np.asarray(cfg.pen_centre_m)
    radial = p[:2] - c
    r = float(np.linalg.norm(radial))
    r_eff = cfg.pen_radius_m - cfg.net_margin_m - r_vehicle_m
    if r >= r_eff and r > 1e-9:
        n = radial / r
        outward = float(vel[:2] @ n)
        if outward > 0:
            vel[:2] -= outward * n
    return vel
